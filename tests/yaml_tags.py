"""YAML with tagged mappings, read and written independently of the
package's loader: a tagged mapping (``!FlexibleJoint {...}``) reads as a
dict with its tag under ``_tag`` (as Drake's typed loader takes it), and
writes back with its tag."""

import yaml


class _Loader(yaml.SafeLoader):
    pass


def _tagged(loader, suffix, node):
    return {"_tag": f"!{suffix}", **loader.construct_mapping(node, deep=True)}


_Loader.add_multi_constructor("!", _tagged)


def load(text: str):
    """The data of a YAML text whose mappings may be tagged."""
    return yaml.load(text, Loader=_Loader)


class _Dumper(yaml.SafeDumper):
    pass


def _represent(dumper, data):
    if "_tag" in data:
        rest = {k: v for k, v in data.items() if k != "_tag"}
        return dumper.represent_mapping(data["_tag"], rest)
    return dumper.represent_dict(data.items())


_Dumper.add_representer(dict, _represent)


def dump(data) -> str:
    """YAML text of `data`, each dict with a ``_tag`` written as tagged."""
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False)
