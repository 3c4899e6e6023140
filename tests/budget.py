"""A fast mode's loop without the machine's speed in it.

Modes 'sqp' and 'rti' stop a sample's solve when its wall-clock budget (δ by
default) runs out, so their loops depend on how fast the machine is at the
time. Tests that compare loops run them with the largest budget allowed,
100·δ (1 s at the built-in scenarios' δ = 0.01 s), which no sample comes
near: measured ≤ 25 ms per sample on a loaded 2-core machine.
"""

UNLIMITED = "controller.time_budget=1.0"


def unlimited(mode: str) -> list[str]:
    """The overrides that take mode `mode`'s loop off the machine's speed."""
    return [] if mode == "converged" else [UNLIMITED]
