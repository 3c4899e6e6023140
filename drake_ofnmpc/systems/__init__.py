"""Systems and diagrams: scenarios, closed-loop wiring and simulation, measurement, disturbance, visualisation."""

# The names a user imports from this subpackage (docs/api), loaded on
# first use so that importing one module does not import the others.
_WHERE = {
    "UncertaintyConfig": "config",
    "FaultConfig": "config",
}

__all__ = sorted(_WHERE)


def __getattr__(name):
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_WHERE))
