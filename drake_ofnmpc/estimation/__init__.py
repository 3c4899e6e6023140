"""State estimation: the extended high-gain + high-gain observer and its config."""

from ..exports import lazy_exports

# The names a user imports from this subpackage (docs/api).
__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "HeldNoise": "held_noise",
    },
)
