"""Models of the class: the model interface (SystemModel), the code generator, the flexible-joint manipulator, the two-link arm, their MultibodyPlants."""

# The names a user imports from this subpackage (docs/api), loaded on
# first use so that importing one module does not import the others.
_WHERE = {
    "TwoLinkParams": "two_link",
    "two_link_model": "two_link",
    "two_link_dynamics": "two_link",
    "MultibodyFlexibleJointManipulator": "multibody",
}

__all__ = sorted(_WHERE)


def __getattr__(name):
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_WHERE))
