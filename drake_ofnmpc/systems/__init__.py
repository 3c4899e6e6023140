"""Systems and diagrams: scenarios, closed-loop wiring and simulation, measurement, disturbance, visualisation."""

from ..exports import lazy_exports

# The names a user imports from this subpackage (docs/api).
__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "UncertaintyConfig": "config",
        "FaultConfig": "config",
        "GeometryConfig": "config",
        "FlexibleJoint": "plants",
        "TwoLink": "plants",
        "UserSystem": "plants",
        "Multibody": "plants",
    },
)
