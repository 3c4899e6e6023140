"""Models of the class: the model interface (SystemModel), the code generator, the flexible-joint manipulator, the two-link arm, their MultibodyPlants."""

from ..exports import lazy_exports

# The names a user imports from this subpackage (docs/api).
__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "TwoLinkParams": "two_link",
        "two_link_model": "two_link",
        "two_link_dynamics": "two_link",
        "MultibodyFlexibleJointManipulator": "multibody",
    },
)
