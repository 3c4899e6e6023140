"""Held white noise and the observer's closed-form response to it
(estimation/held_noise.py, docs/theory.md §6).

Oracles: the noise rebuilt from its definition (tests/reference.py), scipy's
matrix exponential for the linear response, the direct integration of the
same loop (the integrator resolving every sample's transient), and scipy's
Radau on the test's own plant and the observer equations (tests/reference.py)."""

import numpy as np
import pytest
from reference import held_noise, reference_closed_loop
from scipy.linalg import expm

from drake_ofnmpc import load_scenario, simulate
from drake_ofnmpc.estimation.held_noise import (
    HeldNoise,
    HeldNoiseSamples,
    NoiseModes,
)
from drake_ofnmpc.systems.diagrams import build_closed_loop, split_noise


def test_samples_are_the_documented_sequence():
    s = HeldNoiseSamples(std=0.3, seed=7, m=2)
    for k in (0, 1, 1023, 1024, 5000, 3):  # out of order: a pure function of k
        np.testing.assert_array_equal(s(k), held_noise(7, 0.3, k, m=2))
    a = np.array([HeldNoiseSamples(1.0, 3)(k)[0] for k in range(4096)])
    # 4096 standard Gaussians: mean within 4.7 σ/√N = 0.073, std within 10 %
    # (its spread is 1/√(2N) = 1.1 %)
    assert abs(a.mean()) < 0.073 and abs(a.std() - 1.0) < 0.1
    assert not np.array_equal(
        a[:100], [HeldNoiseSamples(1.0, 4)(k)[0] for k in range(100)]
    )


@pytest.mark.parametrize(
    "kind", ["observer", "complex", "real_first", "pair_first", "slow_pair"]
)
def test_modal_response_matches_the_matrix_exponential(kind):
    """ξ(τ) from the modal form = e^{Aτ}ξ0 + (e^{Aτ} − I)A⁻¹B n, exactly."""
    if kind == "observer":
        sc = load_scenario("output_feedback")
        _, parts = build_closed_loop(sc)
        obs = parts["observer"]
        A, _, B = obs.jacobians(np.zeros(5), np.zeros(1), np.zeros(1))
    elif kind == "pair_first":
        # the slowest modes a pair (columns 0, 1), then a real one (column 2)
        A = np.array([[-0.5, 1.0, 0.0], [-1.0, -0.5, 0.0], [1.0, 0.0, -2.0]])
        B = np.array([[0.0], [1.0], [1.0]])
    elif kind == "slow_pair":
        # |λ| = 0.05: a pair whose imaginary part (0.01) is small but not round-off
        A = np.array([[-0.05, 0.01], [-0.01, -0.05]])
        B = np.array([[1.0], [0.0]])
    elif kind == "real_first":
        # the slowest mode real (column 0), then a pair at the odd column 1
        A = np.array([[-0.5, 0.0, 0.0], [1.0, -2.0, 3.0], [0.0, -3.0, -2.0]])
        B = np.array([[1.0], [0.0], [1.0]])
    else:  # complex pairs and a real mode
        A = np.array(
            [
                [-1.0, 5.0, 0.0, 0.0],
                [-5.0, -1.0, 0.0, 0.0],
                [1.0, 0.0, -3.0, 2.0],
                [0.0, 0.0, -8.0, -0.5],
            ]
        )
        B = np.array([[0.0], [1.0], [0.5], [1.0]])
    modes = NoiseModes(A, B)
    pairs = {"observer": 0, "complex": 2, "real_first": 1, "pair_first": 1}
    pairs = pairs.get(kind, 1)
    assert sum(b != 0.0 for _, _, b in modes.blocks) == pairs
    rng = np.random.default_rng(0)
    xi0 = rng.standard_normal(len(A))
    noise = rng.standard_normal(1)
    d, qinf = modes.restart(xi0, noise)
    for tau in (0.0, 1e-6, 3e-5, 1e-4, 0.01):
        E = expm(A * tau)
        exact = E @ xi0 + (E - np.eye(len(A))) @ np.linalg.solve(A, B @ noise)
        got = modes.response(d, qinf, tau)
        # relative to the largest term: round-off of a basis of condition
        # ~3e7 and of expm on a matrix with entries to 1e12 (measured 8.9e-10)
        scale = np.abs(xi0).max() + np.abs(np.linalg.solve(A, B @ noise)).max()
        assert np.abs(got - exact).max() < 1e-8 * scale
        # and ξ' = A ξ + B n (the derivative the observer subtracts)
        q, dq = modes.transient(d, tau)
        dxi = modes.T @ dq
        assert (
            np.abs(dxi - (A @ got + B @ noise)).max() < 1e-8 * np.abs(A).max() * scale
        )


def test_modes_refuse_unstable_or_malformed():
    with pytest.raises(ValueError, match="Hurwitz"):
        NoiseModes(np.array([[1.0]]), np.array([[1.0]]))
    for marginal in (0.0, 0.5):  # a zero and a small positive eigenvalue
        with pytest.raises(ValueError, match="Hurwitz"):
            NoiseModes(np.array([[marginal]]), np.array([[1.0]]))
    for shape in ((2, 3), (3, 2)):  # the package's refusal, not numpy's
        with pytest.raises(ValueError, match="NoiseModes: A .*must be square"):
            NoiseModes(-np.ones(shape), np.ones((shape[0], 1)))
    stable = -np.eye(2)
    for B in (np.ones((3, 1)), np.ones((1, 1)), np.ones(2), np.ones((2, 1, 1))):
        with pytest.raises(ValueError, match="as many rows as A"):
            NoiseModes(stable, B)  # rows ≠ n, or not a matrix
    for A, B in ((np.array([[-1.0, np.nan], [0, -1]]), np.ones((2, 1))),
                 (stable, np.array([[np.inf], [1.0]]))):  # fmt: skip
        with pytest.raises(ValueError, match="finite"):
            NoiseModes(A, B)
    with pytest.raises(ValueError, match="std"):
        HeldNoiseSamples(-1.0, 0)


def _noisy(e, T, split, period=1e-4, std=1e-5, penalty="component"):
    sc = load_scenario(
        "output_feedback",
        [
            f"controller.penalty={penalty}",
            f"duration={T}",
            f"observer.e={e}",
            f"uncertainty.noise_std={std}",
            f"uncertainty.noise_period={period}",
            f"uncertainty.split_noise_response={'true' if split else 'false'}",
        ],
    )
    assert split_noise(sc) == split
    return sc


def test_split_initial_state_and_peaks():
    sc = _noisy(0.02, 0.02, True)
    diagram, parts = build_closed_loop(sc)
    obs = parts["observer"]
    ctx = diagram.CreateDefaultContext()
    oc = obs.GetMyMutableContextFromRoot(ctx)
    w0 = np.array([0.3, -0.2, 0.1, 2.0, -40.0])
    obs.set_observer_state(oc, w0)
    np.testing.assert_allclose(
        obs.get_output_port_observer_state().Eval(oc), w0, rtol=1e-14
    )
    r = simulate(sc)
    # Table 4.1's initial estimate peaks σ̂ at ~7e5 at e = 0.02 within
    # microseconds in both integrations (the peaks are of w = v + ξ)
    d = simulate(_noisy(0.02, 0.02, False))
    np.testing.assert_allclose(
        r.state_peaks["observer"], d.state_peaks["observer"], rtol=1e-3
    )


@pytest.mark.slow
def test_split_agrees_with_direct_and_independent_integration():
    """0.1 s at e = 0.02, noise 1e-5 held every 1e-4 s (1000 samples): the
    split loop against the direct Drake integration and scipy's Radau
    (rtol 1e-7) of the test's own plant with the observer reading y + n_k.
    Measured: X 2.8e-11 (split), 5.3e-11 (direct); u 3.1e-10, 5.3e-9; the
    raw estimate (ẑ, x̂) 1.9e-5 and σ̂ 9.0e-3 (split; σ̂'s noise std is ~5).
    Bounds: 10× the larger measured value. The softening is 'group': its
    first inputs are saturated, so the estimates' differences (σ̂'s noise)
    do not reach u, and the comparison is of the integrations alone (with
    the per-component default, samples 5–7 are unsaturated and u differs
    by 1.5e-4 between the loops, X by 6.2e-6)."""
    T = 0.1
    split = simulate(_noisy(0.02, T, True, penalty="group"))
    direct = simulate(_noisy(0.02, T, False, penalty="group"))
    t, X, W, U = reference_closed_loop(_noisy(0.02, T, True, penalty="group"), T)
    n = len(X)
    assert split.ok and direct.ok
    assert np.abs(split.X[:n] - X).max() < 6e-10
    assert np.abs(direct.X[:n] - X).max() < 6e-10
    assert np.abs(split.u_samples[: len(U), 0] - U).max() < 6e-8
    # the estimate itself (w = v + ξ at the samples), the raw observer state
    assert np.abs(split.observer_state[:n, :4] - W[:, :4]).max() < 2e-4
    assert np.abs(split.observer_state[:n, 4] - W[:, 4]).max() < 0.1
    # fewer steps: measured 0.49× over these 0.1 s, where the peaking of
    # the first 50 ms dominates both; 0.08× over the next 50 ms
    assert split.integrator_steps < 0.75 * direct.integrator_steps


def test_two_channels_split_runs():
    """m = 2: one noise sequence per channel; the split and the direct loop
    agree over the first controller interval (10 ms, 100 noise samples).
    (The next sample sees the peaking estimates at e = 0.02: its hard
    problem is infeasible by slacks of ~10⁴, and the SQP ends at its cap or
    in a QP solver error depending on round-off, so the loops are compared
    before it.)"""
    ov = [
        "duration=0.01",
        "observer.e=0.02",
        "uncertainty.noise_std=1e-5",
        "uncertainty.noise_period=1e-4",
        "uncertainty.noise_integration=as_set",  # the split and its integrator
    ]
    a = simulate(load_scenario("two_link_output_feedback", ov))
    b = simulate(
        load_scenario(
            "two_link_output_feedback", [*ov, "uncertainty.split_noise_response=false"]
        )
    )
    assert a.ok and b.ok
    assert np.abs(a.X - b.X).max() < 1e-5


@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda: HeldNoise(-1e-6, 1e-3), r"HeldNoise\.std = "),
        (lambda: HeldNoise(1e-5, 1e-3, seed=-1), r"HeldNoise\.seed = "),
        (lambda: HeldNoise(1e-5, 0.0), r"HeldNoise\.period = "),
        (lambda: HeldNoiseSamples(-1e-6, 0), r"HeldNoiseSamples\.std = "),
        (lambda: HeldNoiseSamples(1e-5, -1), r"HeldNoiseSamples\.seed = "),
        (lambda: HeldNoiseSamples(1e-5, 0, m=0), r"HeldNoiseSamples\.m = "),
        (lambda: HeldNoiseSamples(1e-5, 0, m=1001), r"HeldNoiseSamples\.m = "),
    ],
)
def test_bad_noise_settings_are_refused_by_name(make, needle):
    """The lower edges of each range (a negative σ or seed, no channel)
    and the upper edge of the channel count (1000) are refused; the edges
    themselves are accepted."""
    with pytest.raises(ValueError, match=needle):
        make()


def test_the_edges_of_the_noise_ranges_are_accepted():
    assert HeldNoise(0.0, 1e-3, seed=0).std == 0.0
    assert HeldNoiseSamples(0.0, 0, m=1).m == 1
    assert HeldNoiseSamples(1e-5, 0, m=1000).m == 1000


@pytest.mark.parametrize("n", [3, 2])  # m + n even and odd (the slices' ends)
def test_defaults_split_and_the_held_response(n):
    """The documented defaults (one channel, seed 0); `split` of a state
    vector; HeldNoiseResponse draws n_k at t_k = k·period, holds it, and
    its ξ(t) continues ξ across a sample (no jump) and follows the modal
    response between samples, at any time after t_k."""
    from pydrake.systems.analysis import Simulator

    from drake_ofnmpc.estimation.held_noise import HeldNoiseResponse

    assert HeldNoiseSamples(1.0, 0).m == 1
    h = HeldNoise(1e-3, 0.01)
    assert h.seed == 0 and h.samples().m == 1
    if n == 3:
        A = np.array([[-0.5, 0.0, 0.0], [1.0, -2.0, 3.0], [0.0, -3.0, -2.0]])
        B = np.array([[1.0], [0.0], [1.0]])
    else:
        A = np.array([[-1.0, 4.0], [-4.0, -1.0]])
        B = np.array([[0.0], [1.0]])
    modes = NoiseModes(A, B)
    src = HeldNoiseResponse(h.samples(1), h.period, modes)
    parts = src.split(np.arange(1.0 + 1 + 2 * n))
    assert parts[0] == 0.0
    np.testing.assert_array_equal(parts[1], [1.0])
    np.testing.assert_array_equal(parts[2], np.arange(2.0, 2 + n))
    np.testing.assert_array_equal(parts[3], np.arange(2.0 + n, 2 + 2 * n))
    sim = Simulator(src)
    ctx = sim.get_mutable_context()
    xi = lambda: src.xi(ctx)  # noqa: E731
    sim.Initialize()
    k = 0
    xi_exact = np.zeros(n)  # ξ(0) = 0; then ξ' = Aξ + B n_k on each hold
    for t in (0.004, 0.01, 0.017, 0.02, 0.0301):
        # Drake: AdvanceTo(t_k) stops before the update at t_k
        while (k + 1) * h.period < t - 1e-12:
            tau = (k + 1) * h.period - k * h.period
            n_k = h.samples(1)(k)
            E = expm(A * tau)
            xi_exact = E @ xi_exact + (E - np.eye(n)) @ np.linalg.solve(A, B @ n_k)
            k += 1
        sim.AdvanceTo(t)
        tau = t - k * h.period
        n_k = h.samples(1)(k)
        E = expm(A * tau)
        want = E @ xi_exact + (E - np.eye(n)) @ np.linalg.solve(A, B @ n_k)
        np.testing.assert_allclose(
            src.GetOutputPort("noise").Eval(ctx), n_k, rtol=0, atol=0
        )
        # values ~6e-6, round-off of the modal basis and of expm: measured
        # 6e-20 (bound 1e-15)
        np.testing.assert_allclose(xi(), want, rtol=0, atol=1e-15)
    assert np.abs(xi_exact).max() > 1e-6  # the response is not trivially zero
    no_modes = HeldNoiseResponse(h.samples(1), h.period)
    assert no_modes.xi(no_modes.CreateDefaultContext()).shape == (0,)
    with pytest.raises(ValueError, match="k = -1: must be >= 0"):
        HeldNoiseSamples(1.0, 0)(-1)
    with pytest.raises(ValueError, match="the modes take 1 noise channels"):
        HeldNoiseResponse(HeldNoiseSamples(1.0, 0, m=2), 0.01, modes)


def test_sizes_and_conditioning_of_the_modes():
    """A nearly defective A (eigenvector condition above 1e12) is refused;
    300 states and 300 noise channels (beyond the integers Python caches,
    where `is` and `==` part) are accepted; the state and the split of a
    two-channel response; a response without modes holds (t_k, n_k) only."""
    from drake_ofnmpc.estimation.held_noise import HeldNoiseResponse

    with pytest.raises(ValueError, match="diagonalisable"):
        NoiseModes(np.array([[-1.0, 1.0], [0.0, -1.0 - 1e-15]]), np.ones((2, 1)))
    big = 300
    modes = NoiseModes(-np.diag(np.arange(1.0, big + 1)), np.eye(big))
    assert (modes.n, modes.m) == (big, big)
    src = HeldNoiseResponse(HeldNoiseSamples(1.0, 0, m=big), 0.01, modes)
    assert src.size == 1 + big + 2 * big
    two = NoiseModes(np.array([[-1.0, 4.0], [-4.0, -1.0]]), np.eye(2))
    src2 = HeldNoiseResponse(HeldNoiseSamples(1.0, 0, m=2), 0.01, two)
    tk, noise, d, qinf = src2.split(np.arange(7.0))
    assert tk == 0.0
    np.testing.assert_array_equal(noise, [1.0, 2.0])
    np.testing.assert_array_equal(d, [3.0, 4.0])
    np.testing.assert_array_equal(qinf, [5.0, 6.0])
    with pytest.raises(ValueError, match="the modes take 2 noise channels"):
        HeldNoiseResponse(HeldNoiseSamples(1.0, 0, m=1), 0.01, two)  # and 1 < 2
    plain = HeldNoiseResponse(HeldNoiseSamples(1.0, 0, m=2), 0.01)
    assert plain.size == 3
    assert plain.GetOutputPort("response").size() == 3
