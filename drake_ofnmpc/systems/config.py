"""Configs of the systems around the loop: `UncertaintyConfig` (the
disturbance torque, `disturbance.py`, and measurement noise,
`measurement.py`) and `FaultConfig` (injected faults: the measurement
channel's NaN and dropout windows, the controller's solver-failure
window)."""

import dataclasses

from .. import validation as V


@dataclasses.dataclass
class UncertaintyConfig:
    """Disturbance and measurement noise acting on the true plant.

    d(t) = disturbance_offset + disturbance_amplitude·sin(disturbance_frequency·t)
    for t ≥ disturbance_start (else 0), added to the plant's torque. The
    measured output is y + n(t): n is Gaussian with standard deviation
    noise_std, drawn every noise_period and held (white, seeded by
    noise_seed); noise_bandwidth > 0 passes it through a first-order
    low-pass filter of that cut-off [rad/s] (band-limited)."""

    disturbance_offset: float = 0.0
    """Constant part of d [N·m]."""
    disturbance_amplitude: float = 0.0
    """Amplitude of the sinusoidal part of d [N·m]."""
    disturbance_frequency: float = 0.0
    """Frequency of the sinusoidal part [rad/s]."""
    disturbance_start: float = 0.0
    """d is zero before this time [s]."""
    noise_std: float = 0.0
    """Standard deviation of the measurement noise [rad]."""
    noise_period: float = 1.0e-3
    """Sample-and-hold period of the noise source [s]."""
    noise_bandwidth: float = 0.0
    """0: white (held samples); > 0: first-order low-pass cut-off [rad/s]."""
    noise_seed: int = 0
    """Seed of the noise (runs are reproducible)."""
    split_noise_response: bool = True
    """White noise into the C++ observer: integrate the observer as
    w = v + ξ(t), with ξ its linear response to the held samples in closed
    form (exact; docs/theory.md §6), so that the integrator never resolves
    the fast transient of each sample. false: the integrator resolves them
    (the direct integration; the same solution, many more steps)."""
    noise_integration: str = "auto"
    """'auto': when white noise is held for less than the controller's δ
    (noise_std > 0, noise_period < δ, noise_bandwidth = 0) with an observer
    in the loop, the run integrates with `FAST_NOISE_INTEGRATION` (the
    explicit Bogacki–Shampine 3 at accuracy 1e-3, resolving each held
    sample itself: split_noise_response off) in place of the scenario's
    simulator settings, and says so: the fastest measured, its cost within
    a few per cent of scipy's Radau where the input chatters
    (docs/theory.md §6). 'as_set': the simulator settings and
    split_noise_response as given, always. A scenario file or override that
    sets simulator.integration_scheme, simulator.accuracy or
    split_noise_response without naming noise_integration gets 'as_set':
    an integration the user chose wins."""

    def validate(self) -> None:
        """Raises a ValueError naming the first bad field (docs/limits.md)."""
        o = "UncertaintyConfig"
        M = V.MAX_MAGNITUDE
        V.number(o, "disturbance_offset", self.disturbance_offset, -M, M)
        V.number(o, "disturbance_amplitude", self.disturbance_amplitude, -M, M)
        V.number(o, "disturbance_frequency", self.disturbance_frequency, -M, M)
        V.number(o, "disturbance_start", self.disturbance_start, -M, M)
        V.number(o, "noise_std", self.noise_std, 0.0, V.MAX_NOISE_STD)
        V.number(o, "noise_bandwidth", self.noise_bandwidth, 0.0, M)
        V.number(o, "noise_period", self.noise_period, 1e-6, M)
        V.integer(o, "noise_seed", self.noise_seed, 0, V.MAX_SEED)
        V.flag(o, "split_noise_response", self.split_noise_response)
        V.choice(o, "noise_integration", self.noise_integration, ("auto", "as_set"))

    @property
    def active(self) -> bool:
        return bool(
            self.noise_std or self.disturbance_offset or self.disturbance_amplitude
        )

    def fast_noise(self, delta: float, observer: bool) -> bool:
        """Whether ``noise_integration: auto`` replaces the integration.

        Parameters
        ----------
        delta : float
            The controller's sample period δ [s].
        observer : bool
            Whether the loop has an observer.

        Returns
        -------
        bool
            True for white noise held for less than `delta` and read by an
            observer.
        """
        return bool(
            self.noise_integration == "auto"
            and observer
            and self.noise_std > 0
            and self.noise_bandwidth == 0
            and self.noise_period < delta * (1.0 - 1e-9)
        )


FAST_NOISE_INTEGRATION = {"integration_scheme": "bogacki_shampine3", "accuracy": 1e-3}
"""The integration `noise_integration: auto` chooses for noise held faster
than δ (with split_noise_response off): where the noise drives σ̂ past its
saturation level, those kinks, not the observer's linear response to each
sample, set the step count, and this explicit method with error control
was the fastest accurate one measured against scipy's Radau
(benchmarks/noise.py; docs/theory.md §6)."""


@dataclasses.dataclass
class FaultConfig:
    """Injected faults, each active on [start, end) (end <= start: never).

    solver failure: every solve in the window is treated as failed (the
    controller falls back); measurement NaN: y reads NaN; dropout: y freezes.
    The measurement channel holds the last finite, fresh y whenever y is not
    finite or dropped, so the observer never integrates a NaN."""

    solver_failure_start: float = 0.0
    """Start of the solver-failure window [s]."""
    solver_failure_end: float = 0.0
    """End of the solver-failure window [s]."""
    measurement_nan_start: float = 0.0
    """Start of the window where y reads NaN [s]."""
    measurement_nan_end: float = 0.0
    """End of the window where y reads NaN [s]."""
    dropout_start: float = 0.0
    """Start of the window where y freezes [s]."""
    dropout_end: float = 0.0
    """End of the window where y freezes [s]."""

    def validate(self) -> None:
        """Raises a ValueError naming the first bad field (docs/limits.md)."""
        for f in dataclasses.fields(self):
            V.number("FaultConfig", f.name, getattr(self, f.name), -1e9, 1e9)

    @staticmethod
    def active(t: float, start: float, end: float) -> bool:
        """Whether a fault window is open at time t.

        Parameters
        ----------
        t : float
            The time [s].
        start, end : float
            The window [start, end) [s]; end ≤ start: never open.

        Returns
        -------
        bool
            t ∈ [start, end), tolerant to the round-off of sample times.
        """
        return V.in_window(t, start, end)

    @property
    def measurement(self) -> bool:
        """Whether a NaN or dropout window is set (the measurement channel
        sits between sensor and observer)."""
        return (
            self.measurement_nan_end > self.measurement_nan_start
            or self.dropout_end > self.dropout_start
        )

    @property
    def any(self) -> bool:
        return any(
            getattr(self, f"{k}_end") > getattr(self, f"{k}_start")
            for k in ("solver_failure", "measurement_nan", "dropout")
        )


GEOMETRY_SUFFIXES = (".sdf", ".urdf")


@dataclasses.dataclass
class GeometryConfig:
    """How a user system is drawn in Meshcat and in animation.html: a model
    file whose joints the state poses, q = positions · X.

    The model is only drawn, never simulated: its masses do not matter, and
    a body that should not float must be welded to the world in the file
    (a free body adds 7 positions). The true configuration is drawn opaque
    and, in output feedback, the estimated one translucent (alpha 0.3)."""

    model_file: str = ""
    """An SDF or URDF file; relative to the scenario file's folder in a
    scenario file, to the working folder in a ``--set``."""
    positions: list[list[float]] = dataclasses.field(default_factory=list)
    """The map from X to the model's positions: one row per position, in
    the order `MultibodyPlant.GetPositionNames` lists them, one column per
    state."""
    planar: bool = False
    """Look at the x–z plane, as for the built-in arms (False: a 3-D view)."""

    def validate(self, n: int) -> None:
        """Checks the fields against a model of n states.

        Parameters
        ----------
        n : int
            The number of states, the number of columns of `positions`.

        Raises
        ------
        ValueError
            Naming the field, its value and what is allowed.
        """
        from pathlib import Path

        o = "GeometryConfig"
        V.text(o, "model_file", self.model_file, max_len=4096)
        path = Path(self.model_file)
        if path.suffix.lower() not in GEOMETRY_SUFFIXES or not path.is_file():
            raise V.refuse(
                o,
                "model_file",
                self.model_file,
                "must be an existing .sdf or .urdf file",
            )
        P = self.positions
        if not isinstance(P, (list, tuple)) or not P:
            raise V.refuse(o, "positions", P, f"must be a list of rows of {n} numbers")
        for row in P:
            V.vector(o, "positions", row, n)
        V.flag(o, "planar", self.planar)
