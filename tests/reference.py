"""Independent tight integration of plant + observer (the tests' oracle).

scipy's Radau on the plant's and the observer's equations written out here
(the observer and its saturation from docs/theory.md §4, sharing no code
with the package's observer; for a model of the interface, its normal
form's φ, a and C_σ), the controller's input held on every [t_i, t_i + δ)
and computed at t_i by the controller logic (`NmpcController.compute`, a
pure function of the estimate, the plan and its metadata) from scipy's own
estimate.

Tolerance: rtol 1e-7, atol 1e-9. Tighter settings hit round-off here: the
EHGO gain β3/e⁶ = 1e12 multiplies y − x̂1, so every derivative evaluation
carries ~1e-4 of absolute round-off noise in σ̂', and error-controlled steps
collapse (measured: rtol 1e-8 needs 1.5 M evaluations for 0.1 s around
t = 0.2 s, rtol 1e-10 1.4 M for one 10-ms sample). rtol 1e-7 agrees with
rtol 1e-8 to 1e-8 where both finish (tests/test_output_feedback.py).
"""

import numpy as np
from scipy.integrate import solve_ivp

from drake_ofnmpc.systems.diagrams import build_closed_loop


def thesis_plant(t, X, u, J_l=1.0, J_r=1.0, Mgl=9.8, k=100.0):
    """Eqs 3.3-3.8 written out here, independently of the package."""
    z1, z2, x1, x2 = X
    return [
        z2,
        -(Mgl / J_l) * np.sin(z1) - (k / J_l) * (z1 - x1),
        x2,
        (k / J_r) * (z1 - x1) + u / J_r,
    ]


def thesis_plant_jacobian(X, J_l=1.0, J_r=1.0, Mgl=9.8, k=100.0):
    """∂(eqs 3.3-3.8)/∂X, written out here, independently of the package."""
    z1 = X[0]
    return np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-(Mgl / J_l) * np.cos(z1) - k / J_l, 0.0, k / J_l, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [k / J_r, 0.0, -k / J_r, 0.0],
        ]
    )


def integrate_plant(x0, t0, t1, u, rtol=1e-11, atol=1e-12):
    """The plant state at t1 from x0 at t0 under the constant input u
    (scipy DOP853 on `thesis_plant`)."""
    sol = solve_ivp(
        thesis_plant,
        (t0, t1),
        np.asarray(x0, float),
        args=(float(u),),
        method="DOP853",
        rtol=rtol,
        atol=atol,
    )
    return sol.y[:, -1]


def held_noise(seed: int, std: float, k: int, m: int = 1) -> np.ndarray:
    """Sample k of the held white noise, rebuilt here from its definition
    (docs/theory.md §6): block b = k // 1024 of standard Gaussians drawn by
    numpy's default generator seeded with [seed, b], times std."""
    b, i = divmod(k, 1024)
    return std * np.random.default_rng([seed, b]).standard_normal((1024, m))[i]


def reference_closed_loop(scenario, T: float, rtol: float = 1e-7, atol: float = 1e-9):
    """Returns (t_samples, X at t_samples, observer state at t_samples, u).

    With measurement noise (white, held every noise_period) the observer
    reads y + n_k on [k h, (k+1) h), and every such interval is a separate
    integration (n jumps at its ends)."""
    _, parts = build_closed_loop(scenario)
    ctrl = parts["controller"]
    p = scenario.plant
    ctx = ctrl.CreateDefaultContext()
    plan, meta = ctrl.plan_and_meta(ctx)
    y = np.concatenate([scenario.X0, scenario.observer.initial_estimate])
    delta = scenario.controller.delta

    unc = scenario.uncertainty
    h = unc.noise_period if unc.noise_std > 0 else delta

    cfg = scenario.observer
    mp = scenario.nominal.params()  # the observer's model of the plant
    levels = reference_levels(cfg, 2, 1)

    def phi(z, x):  # docs/theory.md §4, written out
        return -(mp.Mgl / mp.J_l) * np.sin(z[0]) - (mp.k / mp.J_l) * (z[0] - x[0])

    def a(x, u):
        return -(mp.k / mp.J_r) * x[0] + u[0] / mp.J_r

    def obs_rates(w, u, y):
        return reference_observer_rates(w, [u], [y], phi, a, mp.k / mp.J_r, cfg, 2, 1)

    def rhs(t, y, u, noise):
        return np.concatenate(
            [
                thesis_plant(t, y[:4], u, p.J_l, p.J_r, p.Mgl, p.k),
                obs_rates(y[4:], u, y[2] + noise),
            ]
        )

    def jac(t, y, u, noise):
        J = np.zeros((9, 9))
        J[:4, :4] = thesis_plant_jacobian(y[:4], p.J_l, p.J_r, p.Mgl, p.k)
        J[4:, 4:] = _fd_jacobian(lambda w: obs_rates(w, u, y[2] + noise), y[4:])
        e = 1e-7 * max(1.0, abs(y[2]))
        J[4:, 2] = (
            obs_rates(y[4:], u, y[2] + noise + e)
            - obs_rates(y[4:], u, y[2] + noise - e)
        ) / (2 * e)
        return J

    n = int(round(T / delta))
    Y, U = [y.copy()], []
    for i in range(n):
        u, plan, meta, *_ = ctrl.compute(
            reference_estimate(y[4:], levels, 2, 1), plan, meta
        )
        # the noise intervals [k h, (k+1) h) that meet [iδ, (i+1)δ)
        t, t_end = i * delta, (i + 1) * delta
        while t < t_end - 1e-12 * delta:
            k = int(np.floor(t / h + 1e-9))
            t_next = min(t_end, (k + 1) * h)
            noise = (
                held_noise(unc.noise_seed, unc.noise_std, k)[0]
                if unc.noise_std
                else 0.0
            )
            sol = solve_ivp(
                rhs,
                (t, t_next),
                y,
                method="Radau",
                rtol=rtol,
                atol=atol,
                args=(float(u[0]), noise),
                jac=jac,
            )
            if not sol.success:
                raise RuntimeError(f"reference integration failed: {sol.message}")
            y = sol.y[:, -1]
            t = t_next
        Y.append(y.copy())
        U.append(float(u[0]))
    Y = np.array(Y)
    return np.arange(n + 1) * delta, Y[:, :4], Y[:, 4:], np.array(U)


def two_link_plant(
    t,
    X,
    u,
    m1=1.0,
    m2=1.0,
    l1=1.0,
    lc1=0.5,
    lc2=0.5,
    I1=1 / 12,
    I2=1 / 12,
    J=(1.0, 1.0),
    k=(100.0, 100.0),
    g0=9.81,
):
    """The two-link flexible-joint arm (Spong's reduced model) written out
    here from the Lagrangian, independently of the package: link kinetic
    energy from the centre-of-mass velocities, M q'' + C q' + g = K(θ − q),
    J θ'' = u − K(θ − q); q'' from numpy.linalg.solve."""
    q1, q2, v1, v2, t1, t2, w1, w2 = X
    c2, s2 = np.cos(q2), np.sin(q2)
    M = np.array(
        [
            [
                I1 + I2 + m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2),
                I2 + m2 * (lc2**2 + l1 * lc2 * c2),
            ],
            [I2 + m2 * (lc2**2 + l1 * lc2 * c2), I2 + m2 * lc2**2],
        ]
    )
    h = m2 * l1 * lc2 * s2
    Cv = np.array([-h * (2 * v1 * v2 + v2**2), h * v1**2])
    g = g0 * np.array(
        [
            (m1 * lc1 + m2 * l1) * np.sin(q1) + m2 * lc2 * np.sin(q1 + q2),
            m2 * lc2 * np.sin(q1 + q2),
        ]
    )
    tau = np.array([k[0] * (t1 - q1), k[1] * (t2 - q2)])
    qdd = np.linalg.solve(M, tau - Cv - g)
    u = np.asarray(u, float).reshape(2)
    return np.array(
        [v1, v2, qdd[0], qdd[1], w1, w2, (u[0] - tau[0]) / J[0], (u[1] - tau[1]) / J[1]]
    )


def _fd_jacobian(fun, x, eps=1e-7):
    J = np.empty((x.size, x.size))
    for j in range(x.size):
        d = np.zeros(x.size)
        d[j] = eps * max(1.0, abs(x[j]))
        J[:, j] = (fun(x + d) - fun(x - d)) / (2 * d[j])
    return J


def reference_closed_loop_model(scenario, T, plant, rtol=1e-7, atol=1e-9):
    """As `reference_closed_loop` for a system of the model interface with
    m channels: `plant(t, X, u)` the test's own equations, y = x_1 (the
    states m·2 … m·3 − 1), the observer's equations written out here on the
    model's normal form. Returns (t_samples, X, observer state, U (n, m))."""
    _, parts = build_closed_loop(scenario)
    ctrl, obs = parts["controller"], parts["observer"]
    m = obs.m
    nx = len(scenario.X0)
    iy = np.arange(2 * m, 3 * m)
    ctx = ctrl.CreateDefaultContext()
    plan, meta = ctrl.plan_and_meta(ctx)
    y = np.concatenate([scenario.X0, scenario.observer.initial_estimate])
    delta = scenario.controller.delta

    nf, cfg = obs.nf, scenario.observer  # the model's normal form (φ, a, C_σ)
    r = nf.r
    levels = reference_levels(cfg, r, m)

    def obs_rates(w, u, yy):
        return reference_observer_rates(w, u, yy, nf.phi, nf.a, nf.C, cfg, r, m)

    def rhs(t, y, u):
        return np.concatenate([plant(t, y[:nx], u), obs_rates(y[nx:], u, y[iy])])

    def jac(t, y, u):
        return _fd_jacobian(lambda v: rhs(t, v, u), y)

    n = int(round(T / delta))
    Y, U = [y.copy()], []
    for i in range(n):
        u, plan, meta, *_ = ctrl.compute(
            reference_estimate(y[nx:], levels, r, m), plan, meta
        )
        u = np.asarray(u, float).copy()
        sol = solve_ivp(
            rhs,
            (i * delta, (i + 1) * delta),
            y,
            method="Radau",
            rtol=rtol,
            atol=atol,
            args=(u,),
            jac=jac,
        )
        if not sol.success:
            raise RuntimeError(f"reference integration failed: {sol.message}")
        y = sol.y[:, -1]
        Y.append(y.copy())
        U.append(u)
    Y = np.array(Y)
    return np.arange(n + 1) * delta, Y[:, :nx], Y[:, nx:], np.array(U)


# ------------------------------------------------------------ the observer
# Written out here from docs/theory.md §4 (the general class, m channels),
# sharing nothing with drake_ofnmpc/estimation: the tests' oracle for the
# observer's equations and its saturation.


def reference_levels(cfg, r: int, m: int) -> np.ndarray:
    """The saturation level of each observer state (ẑ1, ẑ2, x̂1…x̂r, σ̂, each
    block m wide) as ObserverConfig documents them: `saturation` if given,
    else sat_z1, sat_z2, sat_x (or sat_x1, sat_x2, none beyond), sat_sigma,
    the same for every channel."""
    if cfg.saturation is not None:
        return np.array(cfg.saturation, float)
    if cfg.sat_x is not None:
        xs = list(cfg.sat_x)
    else:
        xs = [cfg.sat_x1, cfg.sat_x2] + [np.inf] * (r - 2)
    blocks = [cfg.sat_z1, cfg.sat_z2] + xs[:r] + [cfg.sat_sigma]
    return np.array([lv for lv in blocks for _ in range(m)], float)


def reference_estimate(w, levels, r: int, m: int) -> np.ndarray:
    """What the controller sees: (ẑ, x̂) each clipped to ± its own level."""
    k = m * (2 + r)
    w = np.asarray(w, float)[:k]
    return np.clip(w, -levels[:k], levels[:k])


def reference_observer_rates(w, u, y, phi, a, C, cfg, r: int, m: int) -> np.ndarray:
    """(ẑ1, ẑ2, x̂1, …, x̂r, σ̂)' of the EHGO + HGO:

    ẑ1'  = ẑ2 + (α1/e)(C⁻¹ sat_σ(σ̂) − ẑ1)
    ẑ2'  = φ(ẑ, x̂) + (α2/e²)(C⁻¹ sat_σ(σ̂) − ẑ1)
    x̂i'  = x̂(i+1) + (βi/e^{2i})(y − x̂1)        (i < r)
    x̂r'  = σ̂ + a(x̂, u) + (βr/e^{2r})(y − x̂1)
    σ̂'   = C sat_z2(ẑ2) + (β(r+1)/e^{2(r+1)})(y − x̂1)
    """
    e, al, be = cfg.e, cfg.alpha, cfg.beta
    lv = reference_levels(cfg, r, m)
    w = np.asarray(w, float)
    blk = [w[i * m : (i + 1) * m] for i in range(r + 3)]
    z1, z2, xs, sig = blk[0], blk[1], blk[2 : 2 + r], blk[2 + r]
    sat_sig = np.clip(sig, -lv[(2 + r) * m :], lv[(2 + r) * m :])
    sat_z2 = np.clip(z2, -lv[m : 2 * m], lv[m : 2 * m])
    C = np.asarray(C, float).reshape(m, m)
    iz = np.linalg.solve(C, sat_sig) - z1
    iy = np.asarray(y, float) - xs[0]
    x = np.concatenate(xs)
    out = [z2 + al[0] / e * iz, np.atleast_1d(phi(w[: 2 * m], x)) + al[1] / e**2 * iz]
    for i in range(r - 1):
        out.append(xs[i + 1] + be[i] / e ** (2 * (i + 1)) * iy)
    out.append(sig + np.atleast_1d(a(x, u)) + be[r - 1] / e ** (2 * r) * iy)
    out.append(C @ sat_z2 + be[r] / e ** (2 * (r + 1)) * iy)
    return np.concatenate(out)
