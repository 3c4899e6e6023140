"""The sensor between plant and observer: measurement noise, and injected
NaN and dropout faults (UncertaintyConfig, FaultConfig)."""

import math

from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import Adder, FirstOrderLowPassFilter

from ..estimation.held_noise import HeldNoiseResponse, HeldNoiseSamples


class MeasurementChannel(LeafSystem):
    """The sensor between plant and observer, with injected faults.

    Ports: `y` → `y_measured`, and `fault` (1 while a held value is output).
    Every `period` the channel samples its mode: in the NaN window y reads
    NaN, in the dropout window it is frozen; in both it outputs the last
    finite, fresh value it stored, so the observer never integrates a NaN.
    The mode changes only at these sample instants, where the integrator
    stops anyway (a switch inside a step would make error control collapse).
    A non-finite y outside the windows is replaced by the held value too."""

    def __init__(self, faults, period: float = 1e-3):
        LeafSystem.__init__(self)
        self.faults = faults
        self._y = self.DeclareVectorInputPort("y", 1)
        self._held = self.DeclareDiscreteState(3)  # [held y, have one, faulty]
        self.DeclareInitializationUnrestrictedUpdateEvent(self._store)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, period, self._store)
        self.DeclareVectorOutputPort("y_measured", 1, self._calc)
        self.DeclareVectorOutputPort(
            "fault",
            1,
            self._calc_fault,
            prerequisites_of_calc={self.discrete_state_ticket(self._held)},
        )
        self.set_name("measurement_channel")

    def _store(self, context, state):
        t = context.get_time()
        f = self.faults
        y = float(self._y.Eval(context)[0])
        held = context.get_discrete_state(self._held).get_value().copy()
        faulty = f.active(t, f.measurement_nan_start, f.measurement_nan_end) or (
            f.active(t, f.dropout_start, f.dropout_end)
        )
        if not faulty and math.isfinite(y):
            held[0], held[1] = y, 1.0
        held[2] = float(faulty)
        state.get_mutable_discrete_state(self._held).SetFromVector(held)

    def _calc(self, context, output):
        held = context.get_discrete_state(self._held).get_value()
        y = float(self._y.Eval(context)[0])
        if held[2] or not math.isfinite(y):
            y = held[0] if held[1] else 0.0
        output.SetAtIndex(0, y)

    def _calc_fault(self, context, output):
        output.SetAtIndex(0, context.get_discrete_state(self._held).get_value()[2])


def add_measurement_noise(builder, y_port, unc):
    """y + n: Gaussian samples held every noise_period, scaled to noise_std
    and seeded by noise_seed (`HeldNoiseResponse`: a pure function of the
    seed and the sample index), on every channel of y, optionally low-pass
    filtered (band-limited)."""
    m = y_port.size()
    src = builder.AddSystem(
        HeldNoiseResponse(
            HeldNoiseSamples(unc.noise_std, unc.noise_seed, m), unc.noise_period
        )
    )
    noise = src.GetOutputPort("noise")
    if unc.noise_bandwidth > 0:
        lpf = builder.AddSystem(FirstOrderLowPassFilter(1.0 / unc.noise_bandwidth, m))
        lpf.set_name("noise_filter")
        builder.Connect(noise, lpf.get_input_port())
        noise = lpf.get_output_port()
    add = builder.AddSystem(Adder(2, m))
    add.set_name("measured_output")
    builder.Connect(y_port, add.get_input_port(0))
    builder.Connect(noise, add.get_input_port(1))
    return add.get_output_port()
