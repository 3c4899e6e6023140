"""Lazy exports of a subpackage: the names a user imports from it (its
`__all__`, listed in docs/api), each loaded from its module on first use,
so that importing one module of the package does not import the others."""

import importlib


def lazy_exports(package: str, where: dict):
    """(__getattr__, __dir__, __all__) for the subpackage `package`, whose
    public names are the keys of `where`, each found in the module of the
    subpackage its value names (e.g. {'run_sweep': 'sweep'})."""
    names = dict(where)

    def __getattr__(name):
        if name in names:
            module = importlib.import_module(f".{names[name]}", package)
            return getattr(module, name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(vars(importlib.import_module(package))) | set(names))

    return __getattr__, __dir__, sorted(names)
