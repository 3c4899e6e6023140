import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from drake_ofnmpc import load_scenario, simulate
from drake_ofnmpc.systems.disturbance import DisturbanceSource
from drake_ofnmpc.systems.measurement import add_measurement_noise
from drake_ofnmpc.systems.scenario import UncertaintyConfig


def noise_samples(unc, T=2.0, seed=None):
    if seed is not None:
        unc = dataclasses.replace(unc, noise_seed=seed)
    b = DiagramBuilder()
    zero = b.AddSystem(ConstantVectorSource(np.zeros(1)))
    y = add_measurement_noise(b, zero.get_output_port(), unc)
    log = LogVectorOutput(y, b, unc.noise_period)
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    sim.AdvanceTo(T)
    return log.FindLog(ctx).data()[0]


def test_white_noise_statistics_and_seed():
    unc = UncertaintyConfig(noise_std=0.01, noise_period=1e-3, noise_seed=4)
    a = noise_samples(unc)
    assert len(a) > 1500
    # std of 2000 Gaussian samples: within 10 % of noise_std (≈ 6 σ of the
    # estimator's own spread, 1/√(2·2000) ≈ 1.6 %).
    assert abs(np.std(a) - 0.01) < 1e-3 and abs(np.mean(a)) < 1e-3
    np.testing.assert_array_equal(a, noise_samples(unc))  # same seed
    assert not np.array_equal(a, noise_samples(unc, seed=5))


def test_band_limited_noise_is_smoother():
    white = noise_samples(UncertaintyConfig(noise_std=0.01, noise_seed=1))
    bl = noise_samples(
        UncertaintyConfig(noise_std=0.01, noise_seed=1, noise_bandwidth=50.0)
    )
    assert np.std(np.diff(bl)) < 0.2 * np.std(np.diff(white))
    assert 0 < np.std(bl) < np.std(white)


def test_disturbance_source_values():
    d = DisturbanceSource(
        UncertaintyConfig(
            disturbance_offset=1.0,
            disturbance_amplitude=2.0,
            disturbance_frequency=3.0,
            disturbance_start=0.5,
        )
    )
    assert d.value(0.4) == 0.0
    assert d.value(1.0) == pytest.approx(1.0 + 2.0 * np.sin(3.0))


def test_disturbance_enters_the_plant():
    """A constant torque d shifts the closed loop's equilibrium: the state
    feedback NMPC has no integral action, so X(∞) ≠ 0 with d ≠ 0."""
    nominal = simulate(load_scenario("state_feedback", ["duration=3"]))
    dist = simulate(
        load_scenario(
            "state_feedback", ["duration=3", "uncertainty.disturbance_offset=2.0"]
        )
    )
    assert np.abs(dist.X[-1] - nominal.X[-1]).max() > 0.05
    # the solver's own inputs (before any clip) within the bound
    assert dist.ok and np.nanmax(dist.diag("max_abs_u_plan")) <= 20.0 + 1e-6


def test_noisy_output_feedback_is_reproducible():
    ov = [
        "duration=0.05",
        "uncertainty.noise_std=1e-4",
        "uncertainty.noise_period=0.01",
    ]
    a = simulate(load_scenario("output_feedback", ov))
    b = simulate(load_scenario("output_feedback", ov))
    c = simulate(load_scenario("output_feedback", [*ov, "uncertainty.noise_seed=9"]))
    np.testing.assert_array_equal(a.X, b.X)
    assert np.abs(a.observer_state - c.observer_state).max() > 0


def test_model_mismatch_runs_and_differs():
    a = simulate(load_scenario("output_feedback", ["duration=0.5"]))
    b = simulate(
        load_scenario(
            "output_feedback", ["duration=0.5", "model.k=110", "model.J_l=1.1"]
        )
    )
    assert b.scenario.plant.k == 100.0 and b.scenario.nominal.k == 110.0
    assert np.abs(a.X - b.X).max() > 1e-4
    assert b.ok and np.all(np.isfinite(b.u_samples))
    assert np.nanmax(b.diag("max_abs_u_plan")) <= 20.0 + 1e-6


def test_noise_held_faster_than_delta_selects_the_fast_integration():
    """`uncertainty.noise_integration: auto` (the default) replaces the
    simulator's scheme and accuracy, and resolves the noise response in the
    integrator, exactly when white noise is held for less than δ into an
    observer; the scenario itself is not changed. 'as_set', noise held for
    δ, band-limited noise, no noise or no observer keep the settings."""
    from drake_ofnmpc.systems.config import FAST_NOISE_INTEGRATION
    from drake_ofnmpc.systems.diagrams import (
        fast_noise,
        fast_noise_note,
        simulator_config,
        split_noise,
    )

    fast = ["uncertainty.noise_std=1e-5", "uncertainty.noise_period=1e-4"]
    s = load_scenario("output_feedback", fast)
    cfg = simulator_config(s)
    assert fast_noise(s) and not split_noise(s)
    assert cfg.integration_scheme == FAST_NOISE_INTEGRATION["integration_scheme"]
    assert cfg.accuracy == FAST_NOISE_INTEGRATION["accuracy"]
    assert s.simulator.integration_scheme == "radau3"  # the scenario unchanged
    assert "0.0001 s < δ = 0.01 s" in fast_noise_note(s)
    for extra in (
        ["uncertainty.noise_integration=as_set"],
        ["uncertainty.noise_period=0.01"],  # held for δ itself
        ["uncertainty.noise_bandwidth=100"],
        ["uncertainty.noise_std=0"],
        ["observer=null"],
    ):
        k = load_scenario("output_feedback", fast + extra)
        assert not fast_noise(k) and fast_noise_note(k) is None, extra
        assert simulator_config(k).integration_scheme == k.simulator.integration_scheme
    with pytest.raises(ValueError, match="noise_integration.*'fast'"):
        load_scenario("output_feedback", ["uncertainty.noise_integration=fast"])


@pytest.mark.parametrize(
    "override",
    [
        "simulator.integration_scheme=runge_kutta3",
        "simulator.accuracy=1e-4",
        "uncertainty.split_noise_response=false",
    ],
)
def test_an_integration_the_user_sets_wins_over_auto(override, tmp_path):
    """Setting the integration (by override or in a scenario file) without
    naming noise_integration keeps it as set; naming `auto` as well lets
    the rule apply; a built-in scenario's own settings (encoder_noise) and a
    saved scenario read back keep auto."""
    from drake_ofnmpc.systems.diagrams import fast_noise
    from drake_ofnmpc.systems.scenario import save_scenario

    fast = ["uncertainty.noise_std=1e-5", "uncertainty.noise_period=1e-4"]
    s = load_scenario("output_feedback", fast + [override])
    assert s.uncertainty.noise_integration == "as_set" and not fast_noise(s)
    auto = load_scenario(
        "output_feedback", fast + [override, "uncertainty.noise_integration=auto"]
    )
    assert fast_noise(auto)
    import yaml

    group, key = override.split("=")[0].split(".")
    data = {
        "name": "output_feedback",
        "uncertainty": {"noise_std": 1e-5, "noise_period": 1e-4},
    }
    data.setdefault(group, {})[key] = yaml.safe_load(override.split("=")[1])
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(data))
    assert not fast_noise(load_scenario(str(f)))
    assert fast_noise(load_scenario("encoder_noise"))
    saved = tmp_path / "saved.yaml"
    save_scenario(load_scenario("output_feedback", fast), saved)
    assert fast_noise(load_scenario(str(saved)))


def test_the_fast_noise_integration_is_the_one_the_run_uses():
    """The output-feedback scenario with noise at 1e-4 s (auto) and the
    encoder_noise scenario (the same noise, the same integration set by
    hand) give the same loop bit for bit; with 'as_set' the run keeps the
    scenario's radau3 and the closed-form noise response, and differs."""
    fast = [
        "uncertainty.noise_std=1e-5",
        "uncertainty.noise_period=1e-4",
        "duration=0.1",
    ]
    a = simulate(load_scenario("output_feedback", fast))
    b = simulate(load_scenario("encoder_noise", ["duration=0.1"]))
    c = simulate(
        load_scenario(
            "output_feedback", fast + ["uncertainty.noise_integration=as_set"]
        )
    )
    np.testing.assert_array_equal(a.X, b.X)
    np.testing.assert_array_equal(a.u_samples, b.u_samples)
    assert np.abs(a.X - c.X).max() > 0
