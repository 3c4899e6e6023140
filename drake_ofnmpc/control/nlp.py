"""The NLP solvers of the converged mode's reference solves (Ipopt,
NLopt) through MathematicalProgram: their options, and the iteration count
Ipopt reports (read from its output file)."""

import math
import os
import re
import shutil
import tempfile
import time
import weakref

import numpy as np
from pydrake.solvers import IpoptSolver, NloptSolver, SolverOptions


class NlpSolver:
    """One solver with its options, for repeated solves of one program."""

    def __init__(self, solver: str, options: dict):
        self.name = solver
        self._set_solver(solver, options)

    def _set_solver(self, solver: str, options: dict):
        self._options = SolverOptions()
        self._ipopt_log = None
        if solver == "ipopt":
            self.solver = IpoptSolver()
            sid = IpoptSolver.id()
            defaults = {
                "print_level": 0,
                "tol": 1e-8,
                "acceptable_tol": 1e-6,
                "max_iter": 200,
                "sb": "yes",
            }
            options = dict(options)
            # never on the console (stdout carries the command's JSON): a
            # print_level asked for is the level of the log file
            file_level = max(3, int(options.pop("print_level", 3)))
            defaults.update(options)
            for k, v in defaults.items():
                self._options.SetOption(sid, k, v)
            # the log in a private folder, removed with this object or at
            # exit (weakref.finalize), whichever comes first
            folder = tempfile.mkdtemp(prefix="ofnmpc-ipopt-")
            self._cleanup = weakref.finalize(self, shutil.rmtree, folder, True)
            self._ipopt_log = os.path.join(folder, "ipopt.txt")
            self._options.SetOption(sid, "output_file", self._ipopt_log)
            self._options.SetOption(sid, "file_print_level", file_level)
        elif solver == "nlopt":
            self.solver = NloptSolver()
            for k, v in options.items():
                self._options.SetOption(NloptSolver.id(), k, v)
        else:
            raise ValueError(
                f"solver = {solver!r}: the NLP of the OCP supports 'ipopt' and "
                "'nlopt' (the 'sqp' modes live in sqp.py)"
            )
        if not self.solver.available() or not self.solver.enabled():
            raise ValueError(f"solver = {solver!r}: not available in this pydrake")

    def solve(self, prog, z0):
        """(ok, z, status, iterations, wall_s) of prog from z0; never raises
        (a solver must never crash the loop)."""
        t0 = time.perf_counter()
        try:
            result = self.solver.Solve(prog, z0, self._options)
            ok = bool(result.is_success())
            z = np.asarray(result.GetSolution(prog.decision_variables()), float)
            status = str(result.get_solution_result()).split(".")[-1]
        except Exception as err:
            ok, z, status = False, np.full(len(z0), np.nan), f"exception: {err}"
        wall = time.perf_counter() - t0
        return ok, z, status, self._read_iterations(), wall

    def _read_iterations(self) -> int:
        if not self._ipopt_log:
            return -1
        try:
            with open(self._ipopt_log) as fh:
                m = re.search(r"Number of Iterations\.+:\s*(\d+)", fh.read())
            return int(m.group(1)) if m else -1
        except OSError:
            return -1


class NlpOcpSolver:
    """The NLP of a `MultipleShootingOCP`, solved by Ipopt or NLopt.

    Its shared program plus the RK4 defects as one nonlinear constraint, and
    the terminal ellipsoid as a quadratic one: the converged mode's
    independent reference. ``solve(x0, guess)`` as every OCP solver.

    Parameters
    ----------
    ocp : MultipleShootingOCP
        The transcription.
    solver : str
        'ipopt' or 'nlopt'.
    options : dict or None
        The solver's options (checked against its own option list).

    Raises
    ------
    ValueError
        An option the solver does not have, or of the wrong type or range.
    """

    def __init__(self, ocp, solver: str = "ipopt", options: dict | None = None):
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"NlpOcpSolver.options = {options!r}: must be a dict")
        self.ocp = ocp
        self.nlp = self._build(ocp)
        self._x0 = ocp.find_x0_binding(self.nlp)
        self._solver = NlpSolver(solver, options or {})
        self.name = solver

    @staticmethod
    def _build(ocp):
        n, N = ocp.n, ocp.N
        prog = ocp.base_program.Clone()
        dyn_vars = np.concatenate([ocp.Xv.reshape(-1), ocp.Uv.reshape(-1)])
        # Dynamics defects: one vectorised constraint with the exact RK4
        # Jacobian (symbolic RK4 expressions evaluate ~20x slower).
        binding = prog.AddConstraint(
            ocp.defect_evaluator,
            np.zeros(N * n),
            np.zeros(N * n),
            dyn_vars,
            "rk4_defects",
        )
        binding.evaluator().SetGradientSparsityPattern(ocp.defect_sparsity())
        term = ocp.terminal
        if term.kind == "ellipsoid":
            Pa = np.asarray(term.P, float).reshape(n, n) / term.alpha
            xN = ocp.Xv[N]
            with np.errstate(all="ignore"):  # numpy's object loops warn spuriously
                quad = xN.dot(Pa).dot(xN)
            if ocp.soft_terminal:
                # X_N'(P/α)X_N − s ≤ 1: the slack is a relative violation.
                prog.AddConstraint(quad - ocp.Tv[0], -np.inf, 1.0)
            else:
                prog.AddConstraint(quad, -np.inf, 1.0)
        return prog

    def solve(self, x0, guess=None, time_budget=math.inf, **_ignored):
        """Solves the NLP from the current state.

        The NLP solvers cannot be interrupted: `time_budget` is not used (the
        converged mode has none by default). Never raises on solver failure.

        Parameters
        ----------
        x0 : array_like
            The initial state of the horizon, shape (n,).
        guess : numpy.ndarray or None
            The initial guess; None: the state held constant and u = 0.
        time_budget : float
            Not used (see above).
        **_ignored
            Arguments of the other solvers' ``solve``, not used.

        Returns
        -------
        OcpResult
            The solution, its status and the solver's own words in `detail`.
        """
        from .ocp import SolveStatus

        ocp = self.ocp
        x0 = np.asarray(x0, float).reshape(ocp.n)
        if not ocp.valid_state(x0):
            return ocp.invalid_state_result()
        self._x0.evaluator().set_bounds(x0, x0)
        if guess is None:
            guess = ocp.compose(np.tile(x0, (ocp.N + 1, 1)), np.zeros((ocp.N, ocp.m)))
        z0 = np.array(guess, float)
        z0[ocp.layout.node(0)] = x0
        ok, z, detail, iterations, wall = self._solver.solve(self.nlp, z0)
        status = SolveStatus.CONVERGED if ok else SolveStatus.SOLVER_FAILURE
        return ocp.make_result(
            z, status, iterations, wall, usable=ok, detail=detail, defect_check=True
        )
