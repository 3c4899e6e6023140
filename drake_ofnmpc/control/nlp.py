"""The NLP solvers of the converged mode's reference solves (Ipopt,
NLopt) through MathematicalProgram: their options, and the iteration count
Ipopt reports (read from its output file)."""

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
                f"solver = {solver!r}: MultipleShootingOCP supports 'ipopt' and "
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
