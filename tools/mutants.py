"""Mutation check: apply deliberate breakages one at a time and run the
tests that should catch each; every mutant must make at least one fail.

    python tools/mutants.py            # all mutants (~1-2 min on 2 cores)
    python tools/mutants.py --list     # names only
    python tools/mutants.py NAME ...   # some of them

Each mutant replaces one exact snippet of the package source (which must
occur exactly once), runs its test selection with pytest, prints the tests
that failed, and restores the file, also on Ctrl-C. Exit code 1 if any
mutant survives. Needs the `test` extra.
"""

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "drake_ofnmpc"

# (name, file, original, mutated, tests)
MUTANTS = [
    (
        "bounded-multiplier-never-saturates",
        "control/dense_qp.py",
        "            t3 = w_p - u_p  # p's multiplier reaches its bound",
        "            t3 = np.inf  # p's multiplier reaches its bound",
        ["tests/test_dense_qp.py"],
    ),
    (
        "saturated-row-not-brought-back",
        "control/dense_qp.py",
        "        v[idx] = -v[idx]",
        "        v[idx] = -np.inf",
        ["tests/test_dense_qp.py"],
    ),
    (
        "clarabel-solution-not-polished",
        "control/sqp.py",
        "        if self.fast_path:\n            polished = self._polish(F, c, x0, z_new)",
        "        if False:\n            polished = self._polish(F, c, x0, z_new)",
        ["tests/test_sqp.py"],
    ),
    (
        "condensed-slacks-left-out-of-the-cost",
        "control/sqp.py",
        "            cost += float(self._group_w @ s_rows)",
        "            cost += 0.0",
        ["tests/test_sqp.py"],
    ),
    (
        "merit-penalty-carried-between-solves",
        "control/sqp.py",
        "        self._mu = 0.0\n        self._mu_since = 0\n        longest,",
        "        self._mu_since = 0\n        longest,",
        ["tests/test_controller.py"],
    ),
    (
        "solver-guesses-kept-across-runs",
        "control/controller.py",
        "        if self.sqp is not None:\n            self.sqp = SqpMemory(**self._qp_timing)",
        "        pass",
        ["tests/test_controller.py"],
    ),
    (
        "condensed-path-ignores-lower-state-bounds",
        "control/sqp.py",
        "            (x >= self._lo_x).all()",
        "            True",
        ["tests/test_ocp.py"],
    ),
    (
        "budget-relabels-the-last-iteration",  # an rti step reported time_budget
        "control/sqp.py",
        "if it < max_iterations and now - t0 + longest > time_budget:",
        "if now - t0 + longest > time_budget:",
        ["tests/test_ocp.py"],
    ),
    (
        "hard-state-components-dropped",  # only the softened ones constrained
        "control/transcription.py",
        "            hard = list(d.hard_states)",
        "            hard = []",
        ["tests/test_ocp.py"],
    ),
    (
        "sin-enclosure-misses-its-minimum",  # −π/2 + 2kπ inside not checked
        "models/intervals.py",
        "    lo = np.where(bottom | wide, -1.0, np.minimum(s0, s1))",
        "    lo = np.where(wide, -1.0, np.minimum(s0, s1))",
        ["tests/test_certificate.py"],
    ),
    (
        "certificate-remainder-factorial-off-by-one",  # an unsound, tighter bound
        "control/certificate.py",
        "math.factorial(\n            order\n        )",
        "math.factorial(\n            order + 3\n        )",
        ["tests/test_certificate.py"],
    ),
    (
        "certificate-quartic-term-dropped",  # the polynomial part ignored
        "control/certificate.py",
        '            terms[f"degree {o + 1}"] = coef * a ** ((o - 1) / 2)',
        '            terms[f"degree {o + 1}"] = 0.0 * coef * a ** ((o - 1) / 2)',
        ["tests/test_certificate.py"],
    ),
    (
        "cold-start-from-held-state",  # not the LQR rollout
        "control/controller.py",
        "            z0, prep = self.lqr_rollout(x), None",
        "            z0, prep = None, None",
        ["tests/test_controller.py"],
    ),
    (
        "local-cluster-without-worker-config",  # Dask's default workers
        "studies/engine.py",
        "    with dask.config.set(WORKER_CONFIG):",
        "    with dask.config.set({}):",
        ["tests/test_engine.py"],
    ),
    (
        "scenario-load-drops-changed-lists",  # lists equal to any default
        "systems/scenario.py",
        "        elif d is _MISSING or type(v) is not type(d) or v != d:",
        "        elif d is _MISSING or type(v) is not type(d) or (v != d and not isinstance(v, list)):",
        ["tests/test_scenarios.py"],
    ),
    (
        "scenario-yaml-keeps-none-fields",  # Drake's dump omits them
        "systems/scenario.py",
        "            if v is not None:\n                out[name] = _plain(v)",
        "            out[name] = _plain(v)",
        ["tests/test_scenarios.py"],
    ),
    (
        "noise-response-not-continued",  # ξ restarted from zero at every sample
        "estimation/held_noise.py",
        "        return q - qinf, qinf",
        "        return 0.0 * q - qinf, qinf",
        ["tests/test_held_noise.py"],
    ),
    (
        "noise-response-derivative-dropped",  # v' = F(v + ξ) without − ξ'
        "estimation/observer.py",
        "            dyn_w = ref.derivatives(w_full, u, y + n_in) - dxi_in",
        "            dyn_w = ref.derivatives(w_full, u, y + n_in) - 0.0 * dxi_in",
        ["tests/test_held_noise.py"],
    ),
    (
        "observer-misprinted-sign",  # the thesis's "+ (k/J_r) x̂1" in x̂2'
        "models/interface.py",
        "            X = np.array([*([0.0 * x[0]] * (2 * m)), *x], dtype=object)",
        "            X = np.array([*([0.0 * x[0]] * (2 * m)), *(-x[:m]), *x[m:]], dtype=object)",
        ["tests/test_observer.py", "tests/test_output_feedback.py"],
    ),
    (
        "terminal-penalty-dropped",
        "control/transcription.py",
        "                Hk = Hk + self.P\n",
        "                Hk = Hk + 0.0 * self.P\n",
        [
            "tests/test_transcription.py",
            "tests/test_terminal.py",
            "tests/test_controller.py",
        ],
    ),
    (
        "sqp-one-iteration",
        "control/sqp.py",
        "        while run.it < max_iterations:",
        "        while run.it < min(max_iterations, 1):",
        ["tests/test_sqp.py", "tests/test_controller.py"],
    ),
    (
        "slacks-ignored",  # hard feasibility reported whatever the slacks
        "control/transcription.py",
        "        hard = ok and (not self.soft or max_slack <= self.feasibility_tol)",
        "        hard = ok",
        ["tests/test_controller.py", "tests/test_state_feedback.py"],
    ),
    (
        "zoh-replaced-by-feedthrough",
        "control/controller.py",
        '        self._u_port = self.DeclareStateOutputPort("control", self._u_index)',
        '        self._u_port = self.DeclareVectorOutputPort("control", m, '
        "lambda c, o: o.SetFromVector(self.lqr_input(self._x_port.Eval(c))))",
        ["tests/test_controller.py"],
    ),
    (
        "integrator-restart-removed",
        "systems/diagrams.py",
        "        integrator.Initialize()\n",
        "        pass\n",
        ["tests/test_output_feedback.py"],
    ),
    (
        "Q-and-R-swapped",
        "control/controller.py",
        "            model, Q, R, u_bounds, x_max, config.kappa_fraction, alpha=alpha",
        "            model, R, Q, u_bounds, x_max, config.kappa_fraction, alpha=alpha",
        ["tests/test_controller.py"],
    ),
    (
        "lqr-fallback-sign-flipped",
        "control/controller.py",
        "        u = -self.terminal.K @ np.asarray(x, float)",
        "        u = self.terminal.K @ np.asarray(x, float)",
        ["tests/test_controller.py"],
    ),
    (
        "l1-weight-divided-by-1e4",
        "control/ocp.py",
        "            state_l1=w_x,\n",
        "            state_l1=w_x / 1e4,\n",
        [
            "tests/test_ocp.py",
            "tests/test_sqp.py",
            "tests/test_controller.py",
            "tests/test_transcription.py",
        ],
    ),
    (
        "sweep-ignores-a-grid-key",
        "studies/sweep.py",
        '        out = [f"{k}={_override_text(v)}" for k, v in values.items()]',
        '        out = [f"{k}={_override_text(v)}" for k, v in list(values.items())[:-1]]',
        ["tests/test_cli.py", "tests/test_hostile.py", "tests/test_plan.py"],
    ),
    (
        "clip-instead-of-constraint",  # the QP's input bound dropped, u clipped
        "control/transcription.py",
        "            np.tile(self.u_lo, N),\n            np.tile(self.u_hi, N),",
        "            -1e9 * np.ones(N * m),\n            1e9 * np.ones(N * m),",
        ["tests/test_controller.py", "tests/test_state_feedback.py"],
    ),
    (
        "animation-frozen",  # every frame shows the first configuration
        "systems/visualization.py",
        "            port.FixValue(ctx, self.positions(X[i], None if Xhat is None else Xhat[i]))",
        "            port.FixValue(ctx, self.positions(X[0], None if Xhat is None else Xhat[0]))",
        ["tests/test_animation.py"],
    ),
    (
        "multibody-spring-dropped",
        "models/multibody.py",
        '            dyn.find("spring_stiffness").text = repr(p.k)',
        '            dyn.find("spring_stiffness").text = repr(0.0 * p.k)',
        ["tests/test_multibody.py"],
    ),
    (
        "codegen-sin-as-cos",
        "models/codegen.py",
        '    ExpressionKind.Sin: "np.sin",',
        '    ExpressionKind.Sin: "np.cos",',
        ["tests/test_system_model.py"],
    ),
    (
        "normal-form-chain-unchecked",
        "models/interface.py",
        "        if np.abs(F[:, block(0)] - pts[:, block(1)]).max() > tol:",
        "        if False:",
        ["tests/test_system_model.py"],
    ),
    (
        "slack-weights-per-group-ignored",  # every slack charged the state weight
        "control/ocp.py",
        "            terminal_l1=w_t,\n",
        "            terminal_l1=w_x,\n",
        ["tests/test_ocp.py", "tests/test_controller.py"],
    ),
    (
        "group-penalty-certified-per-row",  # a looser certificate: wrong QPs
        "control/sqp.py",
        '        per = ocp.penalty == "component"',
        "        per = True",
        ["tests/test_sqp.py"],
    ),
    (
        "mimo-channels-crossed",  # each EHGO fed the other channel's output
        "estimation/observer.py",
        "        innov_y = y - x[0:m]",
        "        innov_y = y[::-1] - x[0:m]",
        [  # (the closed loops with crossed channels run away slowly)
            "tests/test_two_link.py::test_m1_through_the_mimo_paths_gives_the_single_link",
            "tests/test_two_link.py::test_channel_eigenvalues_against_drake_linearize",
        ],
    ),
    (
        "soft-ellipsoid-curvature-dropped",
        "control/sqp.py",
        "        H2 = H + mu * curvature",
        "        H2 = H",
        ["tests/test_sqp.py", "tests/test_two_link.py"],
    ),
    (
        "hurwitz-check-removed",
        "validation.py",
        "    if not np.all(roots.real < 0):",
        "    if False:",
        ["tests/test_observer.py", "tests/test_hostile.py"],
    ),
]


def run(mutant) -> tuple[bool, list[str], float]:
    name, rel, old, new, tests = mutant
    path = PKG / rel
    src = path.read_text()
    if src.count(old) != 1:
        raise SystemExit(
            f"mutant {name}: the snippet occurs {src.count(old)} times in {rel}"
        )
    t0 = time.perf_counter()
    for cached in path.parent.glob(f"__pycache__/{path.stem}.*.pyc"):
        cached.unlink()  # (and none is written while the mutant runs)
    try:
        path.write_text(src.replace(old, new))
        p = subprocess.run(
            [
                sys.executable,
                "-m",
                "pytest",
                "-q",
                "-p",
                "no:cacheprovider",
                "--maxfail=3",
                *tests,
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            # no bytecode: a mutant of the source's size written within the
            # same second would run from the stale .pyc
            env=dict(os.environ, PYTHONDONTWRITEBYTECODE="1"),
        )
    finally:
        path.write_text(src)
    failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", p.stdout, re.M)
    # caught = a test failed (or errored): a pytest run that broke before
    # running any test says nothing about the mutant
    caught = p.returncode != 0 and bool(failed)
    if p.returncode != 0 and not failed:
        tail = (p.stdout + p.stderr).strip().splitlines()[-3:]
        raise SystemExit(f"mutant {name}: pytest did not run the tests: {tail}")
    return caught, failed, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="mutants to run (default: all)")
    ap.add_argument("--list", action="store_true")
    args = ap.parse_args(argv)
    chosen = [m for m in MUTANTS if not args.names or m[0] in args.names]
    if args.list:
        print("\n".join(m[0] for m in MUTANTS))
        return 0
    survived = 0
    for m in chosen:
        caught, failed, wall = run(m)
        survived += not caught
        verdict = "caught" if caught else "SURVIVED"
        print(
            f"{m[0]:32s} {verdict:9s} {wall:6.1f} s  {', '.join(failed) or '-'}",
            flush=True,
        )
    print(f"{len(chosen) - survived}/{len(chosen)} mutants caught")
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
