"""The disturbance torque of the robustness studies (UncertaintyConfig)."""

import math

from pydrake.systems.framework import LeafSystem


class DisturbanceSource(LeafSystem):
    """d(t) = offset + amplitude·sin(frequency·t) for t ≥ start, else 0
    (UncertaintyConfig). Output port `disturbance`."""

    def __init__(self, unc):
        LeafSystem.__init__(self)
        self.unc = unc
        self.DeclareVectorOutputPort("disturbance", 1, self._calc)
        self.set_name("disturbance")

    def value(self, t: float) -> float:
        u = self.unc
        if t < u.disturbance_start:
            return 0.0
        return u.disturbance_offset + u.disturbance_amplitude * math.sin(
            u.disturbance_frequency * t
        )

    def _calc(self, context, output):
        output.SetAtIndex(0, self.value(context.get_time()))
