"""`ObserverConfig`: the extended high-gain observer's settings (docs/theory.md §4; Table 4.1)."""

import dataclasses
import math

from .. import validation as V


@dataclasses.dataclass
class ObserverConfig:
    """Extended high-gain + high-gain observer settings (docs/theory.md §4, Table 4.1)."""

    e: float = 0.01
    """High-gain parameter e > 0 (EHGO ~ 1/e², HGO ~ 1/e)."""
    alpha: list[float] = dataclasses.field(default_factory=lambda: [15.0, 6.0])
    """HGO gains: s² + α1 s + α2 Hurwitz."""
    beta: list[float] = dataclasses.field(default_factory=lambda: [12.0, 14.0, 1.0])
    """EHGO gains: s³ + β1 s² + β2 s + β3 Hurwitz."""
    sat_z1: float = 5.0
    """Saturation level of ẑ1 seen by the controller."""
    sat_z2: float = 5.0
    """Saturation level of ẑ2 (seen by the controller and used in σ̂')."""
    sat_sigma: float = 70.0
    """Saturation level of σ̂ used in the HGO."""
    sat_x1: float = math.inf
    """Saturation level of x̂1 seen by the controller (thesis: none)."""
    sat_x2: float = math.inf
    """Saturation level of x̂2 seen by the controller (thesis: none)."""
    sat_x: list[float] | None = None
    """Saturation levels of x̂1, …, x̂r seen by the controller, one per
    estimate (r = the relative degree); null: sat_x1, sat_x2 and none for
    x̂3, …"""
    saturation: list[float] | None = None
    """One level per observer state, in its order (ẑ1, ẑ2, x̂1, …, x̂r, σ̂;
    each block m wide for m output channels): the ẑ and x̂ levels bound the
    estimate the controller sees, ẑ2's and σ̂'s also the observer's own
    sat(ẑ2) and sat(σ̂); inf: no saturation. null: the per-channel levels
    sat_z1, sat_z2, sat_x (or sat_x1, sat_x2) and sat_sigma, for every
    channel."""
    initial_estimate: list[float] | None = None
    """(ẑ1, ẑ2, x̂1, …, x̂r, σ̂)(0), each block m wide (m(r + 3) entries);
    null: zero. (The thesis's, Table 4.1, is in its scenario files.)"""

    def validate(self, r: int, m: int) -> None:
        """Checks every field; raises on the first bad one (docs/limits.md).

        Parameters
        ----------
        r : int
            The relative degree of each output channel (the manipulator: 2),
            which sizes β, sat_x and the observer state.
        m : int
            The number of output channels (the manipulator: 1).

        Raises
        ------
        ValueError
            Naming the field, its value and what is allowed.
        """
        o = "ObserverConfig"
        V.integer(o + ".validate", "r", r, 1, 1000)
        V.integer(o + ".validate", "m", m, 1, 1000)
        V.number(o, "e", self.e, V.MIN_OBSERVER_E, 1.0)
        V.hurwitz(o, "alpha", self.alpha, 2)
        V.hurwitz(o, "beta", self.beta, r + 1)
        for name in ("sat_z1", "sat_z2", "sat_sigma"):
            V.positive(o, name, getattr(self, name))
        for name in ("sat_x1", "sat_x2"):
            V.positive(o, name, getattr(self, name), allow_inf=True)
        if self.sat_x is not None:
            ok = isinstance(self.sat_x, (list, tuple)) and len(self.sat_x) == r
            ok = ok and all(V.is_number(v) and v > 0 for v in self.sat_x)
            if not ok:
                raise ValueError(
                    f"{o}.sat_x = {V.show(self.sat_x)}: must be {r} levels > 0 "
                    "(inf: no saturation), one per x̂1, …, x̂r"
                )
        k = m * (r + 3)
        if self.saturation is not None:
            ok = isinstance(self.saturation, (list, tuple))
            ok = ok and len(self.saturation) == k
            ok = ok and all(V.is_number(v) and v > 0 for v in self.saturation)
            if not ok:
                raise ValueError(
                    f"{o}.saturation = {V.show(self.saturation)}: must be {k} levels "
                    f"> 0 (inf: none), one per observer state (ẑ1, ẑ2, x̂1, …, x̂{r}, "
                    f"σ̂; each {m} wide)"
                )
        if self.initial_estimate is not None:
            V.vector(o, "initial_estimate", self.initial_estimate, k)

    def initial_state(self, r: int, m: int) -> list[float]:
        """The observer's initial estimate.

        Parameters
        ----------
        r : int
            The relative degree of each output channel.
        m : int
            The number of output channels.

        Returns
        -------
        list of float
            (ẑ1, ẑ2, x̂1, …, x̂r, σ̂)(0), of length m·(r + 3):
            `initial_estimate`, or zeros where it is null.
        """
        if self.initial_estimate is None:
            return [0.0] * (m * (r + 3))
        return [float(v) for v in self.initial_estimate]
