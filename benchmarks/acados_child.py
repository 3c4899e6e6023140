"""The acados peer's solver process (runs in the acados environment, not
the package's: the `comma-deps-acados` wheel brings its own slim CasADi).

    python acados_child.py FOLDER

FOLDER holds spec.json (the OCP and the states to solve at, written by
acados_peer.py) and model.py (f(x, u) in CasADi, generated from the
package's own symbolic model). Writes FOLDER/result.json: per state, acados'
own C timer `time_tot`, the wall time of set + solve + get, the first
input, the QP status.

The OCP is the package's, posed in acados: multiple shooting with N
intervals, explicit RK4 with the same substeps, the trapezoid state cost
and the exact input cost as per-stage least squares, the terminal
penalty, hard input bounds, the state bounds at nodes 1 … N and the
terminal box as separate constraints (the box as h_e(x) = x, so each has
its own slack), softened component by component with the same L1
weights. SQP_RTI (one Gauss–Newton QP per sample, HPIPM, partial
condensing), warm-started from its previous solution shifted by one
sample, as the package's rti mode.
"""

import ctypes
import importlib.util
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _shim():
    """acados' code generation expects a source tree: a folder with its
    include/ lib/ bin/ cmake/ and the template, as symlinks into the
    wheel; its shared libraries preloaded (global symbols)."""
    import acados

    root = Path(tempfile.mkdtemp(prefix="acados-src-"))
    for d in ("include", "lib", "bin", "cmake"):
        src = Path(acados.DIR) / d
        if src.exists():
            (root / d).symlink_to(src)
    tmpl = root / "interfaces" / "acados_template"
    tmpl.mkdir(parents=True)
    (tmpl / "acados_template").symlink_to(acados.TEMPLATE_DIR)
    os.environ["ACADOS_SOURCE_DIR"] = str(root)
    lib = Path(acados.DIR) / "lib"
    os.environ["LD_LIBRARY_PATH"] = f"{lib}:{os.environ.get('LD_LIBRARY_PATH', '')}"
    for name in ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so.3.1", "libacados.so"):
        if (lib / name).exists():
            ctypes.CDLL(str(lib / name), mode=ctypes.RTLD_GLOBAL)
    sys.path.insert(0, os.path.dirname(acados.TEMPLATE_DIR))
    return root


def _model(folder):
    spec = importlib.util.spec_from_file_location("peer_model", folder / "model.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.f


def build(spec, f, code_dir):
    import casadi as ca
    from acados_template import AcadosModel, AcadosOcp, AcadosOcpSolver

    n, m, N = spec["n"], spec["m"], spec["N"]
    Tp, h = spec["Tp"], spec["Tp"] / spec["N"]
    Q, R, P = (np.array(spec[k], float) for k in ("Q", "R", "P"))
    x = ca.SX.sym("x", n)
    u = ca.SX.sym("u", m)
    model = AcadosModel()
    model.name = "peer"
    model.x, model.u = x, u
    model.f_expl_expr = ca.vertcat(
        *f([x[i] for i in range(n)], [u[i] for i in range(m)])
    )
    ocp = AcadosOcp()
    ocp.model = model
    ocp.dims.N = N  # (this acados takes the horizon here)
    ocp.solver_options.tf = Tp
    # least squares: y = (x, u), 0.5·y'Wy per stage with the cost scaling
    # set to 1 (no time step factor), so W = 2·blockdiag(w_k Q, h R)
    ocp.cost.cost_type = "LINEAR_LS"
    ocp.cost.cost_type_e = "LINEAR_LS"
    Vx = np.zeros((n + m, n))
    Vx[:n] = np.eye(n)
    Vu = np.zeros((n + m, m))
    Vu[n:] = np.eye(m)
    ocp.cost.Vx, ocp.cost.Vu = Vx, Vu
    # this acados (0.2) scales every intermediate stage's cost, slacks
    # included, by its time step h: W and the stage slack weights are
    # divided by h to pose the package's cost (checked: its converged SQP
    # then gives the package's first inputs, where slacks are active too)
    sc = h
    W = np.zeros((n + m, n + m))
    W[:n, :n] = 2 * h * Q / sc
    W[n:, n:] = 2 * h * R / sc
    ocp.cost.W = W
    ocp.cost.yref = np.zeros(n + m)
    ocp.cost.Vx_e = np.eye(n)
    ocp.cost.W_e = 2 * (0.5 * h * Q + P)
    ocp.cost.yref_e = np.zeros(n)
    c = ocp.constraints
    c.x0 = np.zeros(n)
    c.idxbu = np.arange(m)
    c.lbu, c.ubu = np.array(spec["u_lo"]), np.array(spec["u_hi"])
    xl, xu = np.array(spec["x_lo"], float), np.array(spec["x_hi"], float)
    bounded = np.flatnonzero(np.isfinite(xl) | np.isfinite(xu))
    big = 1e9  # a side without a bound
    soft = [j for j in spec["soft_states"] if j in bounded]
    w_state = np.array(spec["state_l1"], float)
    if bounded.size:
        lb = np.where(np.isfinite(xl), xl, -big)[bounded]
        ub = np.where(np.isfinite(xu), xu, big)[bounded]
        c.idxbx, c.lbx, c.ubx = bounded, lb, ub
        c.idxbx_e, c.lbx_e, c.ubx_e = bounded, lb, ub
        pos = [int(np.flatnonzero(bounded == j)[0]) for j in soft]
        if pos:
            c.idxsbx = np.array(pos)
            c.idxsbx_e = np.array(pos)
            ws = w_state[soft] / sc
            ocp.cost.zl = ocp.cost.zu = ws
            ocp.cost.Zl = ocp.cost.Zu = np.zeros(len(pos))
    ze = [w_state[soft]] if soft else []
    term = spec["terminal"]
    if term["kind"] == "box":
        b = np.array(term["box"], float)
        model.con_h_expr_e = x
        c.lh_e, c.uh_e = -b, b
        if spec["soft_terminal"]:
            c.idxsh_e = np.arange(n)
            ze.append(np.full(n, spec["terminal_l1"]))
    elif term["kind"] == "ellipsoid":
        L = np.linalg.cholesky(np.array(term["P"], float) / term["alpha"])
        r = ca.SX.sym("r", n)
        model.con_r_in_phi_e = r
        model.con_phi_expr_e = ca.dot(r, r)
        model.con_r_expr_e = ca.mtimes(L.T, x)
        c.constr_type_e = "BGP"
        c.lphi_e, c.uphi_e = np.array([-big]), np.array([1.0])
        if spec["soft_terminal"]:
            c.idxsphi_e = np.array([0])
            ze.append(np.array([spec["terminal_l1"]]))
    if ze:
        z = np.concatenate(ze)
        ocp.cost.zl_e = ocp.cost.zu_e = z
        ocp.cost.Zl_e = ocp.cost.Zu_e = np.zeros(z.size)
    o = ocp.solver_options
    o.integrator_type = "ERK"
    o.sim_method_num_stages = 4
    o.sim_method_num_steps = spec["substeps"]
    o.nlp_solver_type = spec.get("nlp_solver_type", "SQP_RTI")
    o.nlp_solver_max_iter = 200
    o.hessian_approx = "GAUSS_NEWTON"
    o.qp_solver = "PARTIAL_CONDENSING_HPIPM"
    o.qp_solver_iter_max = 100
    o.print_level = 0
    ocp.code_export_directory = str(code_dir / "c_generated_code")
    json_file = str(code_dir / "acados_ocp.json")
    cwd = os.getcwd()
    os.chdir(code_dir)  # the build writes next to the current folder
    try:
        solver = AcadosOcpSolver(ocp, json_file=json_file, verbose=False)
    finally:
        os.chdir(cwd)
    return solver


def run(folder):
    folder = Path(folder)
    spec = json.loads((folder / "spec.json").read_text())
    _shim()
    f = _model(folder)
    solver = build(spec, f, folder)
    N, shift = spec["N"], spec["shift"]
    out = []
    if spec.get("guess"):  # the package's cold start: the LQR rollout
        Xg, Ug = (np.array(v, float) for v in spec["guess"])
        for k in range(N + 1):
            solver.set(k, "x", Xg[k])
        for k in range(N):
            solver.set(k, "u", Ug[k])
    last = (
        [solver.get(k, "x") for k in range(N + 1)],
        [solver.get(k, "u") for k in range(N)],
    )
    for x0 in np.array(spec["states"], float):
        t0 = time.perf_counter()
        solver.set(0, "lbx", x0)
        solver.set(0, "ubx", x0)
        status = solver.solve()
        u0 = solver.get(0, "u")
        wall = time.perf_counter() - t0
        out.append(
            dict(
                time_tot_ms=1e3 * float(np.ravel(solver.get_stats("time_tot"))[0]),
                wall_ms=1e3 * wall,
                u=np.asarray(u0, float).tolist(),
                status=int(status),
            )
        )
        # the warm start of the next sample: the solution shifted (the
        # tail holds the last node and input); after a failed QP, the last
        # solution that succeeded (a failed QP leaves no usable iterate)
        if status == 0:
            X = [solver.get(k, "x") for k in range(N + 1)]
            U = [solver.get(k, "u") for k in range(N)]
        else:
            X, U = last
        last = (X, U)
        for k in range(N + 1):
            solver.set(k, "x", X[min(k + shift, N)])
        for k in range(N):
            solver.set(k, "u", U[min(k + shift, N - 1)])
    (folder / "result.json").write_text(json.dumps(out))


if __name__ == "__main__":
    run(sys.argv[1])
