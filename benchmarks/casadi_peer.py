"""The peer everyone knows: the same OCP in CasADi + Ipopt (bench extra).

Same transcription as drake_ofnmpc.control.transcription: multiple shooting, RK4
with M substeps per interval, trapezoid state cost, exact input cost,
terminal penalty X_N'PX_N, hard |u| ≤ u_max, state box and terminal set
(box or QIH ellipsoid) softened with one slack per node and an L1 weight;
f translated from the model's own symbolic expressions (any SystemModel:
the manipulator, the two-link arm). Ipopt with
the exact Hessian (CasADi's AD), MUMPS, warm-started from the previous
primal and dual solution.
"""

import time

import casadi as ca
import numpy as np


def to_casadi(expr, table):
    """A Drake symbolic Expression as a CasADi SX, variables looked up by id
    in `table` (a translation of the expression tree, written for the
    benchmark: the model is the package's one f, not a second copy)."""
    from pydrake.symbolic import Expression, ExpressionKind, Variable

    unary = {
        ExpressionKind.Sin: ca.sin,
        ExpressionKind.Cos: ca.cos,
        ExpressionKind.Tan: ca.tan,
        ExpressionKind.Asin: ca.asin,
        ExpressionKind.Acos: ca.acos,
        ExpressionKind.Atan: ca.atan,
        ExpressionKind.Sinh: ca.sinh,
        ExpressionKind.Cosh: ca.cosh,
        ExpressionKind.Tanh: ca.tanh,
        ExpressionKind.Exp: ca.exp,
        ExpressionKind.Log: ca.log,
        ExpressionKind.Sqrt: ca.sqrt,
        ExpressionKind.Abs: ca.fabs,
    }
    memo = {}

    def walk(e):
        if isinstance(e, (int, float)):
            return float(e)
        if isinstance(e, Variable):
            e = Expression(e)
        key = e.to_string()
        if key in memo:
            return memo[key]
        kind = e.get_kind()
        if kind == ExpressionKind.Constant:
            out = float(e.Evaluate())
        elif kind == ExpressionKind.Var:
            out = table[e.Unapply()[1][0].get_id()]
        else:
            args = [walk(a) for a in e.Unapply()[1]]
            if kind == ExpressionKind.Add:
                out = args[0]
                for a in args[1:]:
                    out = out + a
            elif kind == ExpressionKind.Mul:
                out = args[0]
                for a in args[1:]:
                    out = out * a
            elif kind == ExpressionKind.Div:
                out = args[0] / args[1]
            elif kind == ExpressionKind.Pow:
                out = args[0] ** args[1]
            elif kind in unary:
                out = unary[kind](args[0])
            elif kind == ExpressionKind.Atan2:
                out = ca.atan2(args[0], args[1])
            else:
                raise ValueError(f"{kind} not translated")
        memo[key] = out
        return out

    return walk(expr)


class CasadiModelOcp:
    """The OCP of a `SystemModel` (any n, m) as drake_ofnmpc transcribes
    it: multiple shooting, RK4 with `substeps` per interval, trapezoid
    state cost, exact input cost, X_N'PX_N, hard |u_i| ≤ u_max, the state
    box softened with one slack per node, the terminal ellipsoid
    X_N'(P/α)X_N ≤ 1 + s (or a box |X_Nj| ≤ b_j + s) softened, L1 weights; f translated from the
    model's symbolic expressions. Ipopt (exact Hessian, MUMPS) warm-started
    from the shifted previous primal and dual solution."""

    def __init__(
        self,
        model,
        Q,
        R,
        Tp,
        N,
        u_max,
        x_max,
        P,
        alpha=None,
        substeps=1,
        slack_weight=1e4,
        tol=1e-8,
        terminal_box=None,
    ):
        n, m, h = model.n, model.m, Tp / N
        X = ca.SX.sym("X", n)
        u = ca.SX.sym("u", m)
        table = {v.get_id(): X[i] for i, v in enumerate(model._X)}
        table.update({v.get_id(): u[i] for i, v in enumerate(model._U)})
        f = ca.vertcat(*[to_casadi(e, table) for e in model.f_expr])
        fun = ca.Function("f", [X, u], [f])
        dt = h / substeps
        Xk = X
        for _ in range(substeps):
            k1 = fun(Xk, u)
            k2 = fun(Xk + dt / 2 * k1, u)
            k3 = fun(Xk + dt / 2 * k2, u)
            k4 = fun(Xk + dt * k3, u)
            Xk = Xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        F = ca.Function("F", [X, u], [Xk])
        Xs = ca.SX.sym("Xs", n, N + 1)
        Us = ca.SX.sym("Us", m, N)
        S = ca.SX.sym("S", N)
        T = ca.SX.sym("T", 1)
        x0 = ca.SX.sym("x0", n)
        Q, R, P = (np.asarray(a, float) for a in (Q, R, P))
        J = 0
        g, lbg, ubg = [Xs[:, 0] - x0], [0] * n, [0] * n
        for k in range(N + 1):
            w = 0.5 * h if k in (0, N) else h
            J += w * ca.mtimes([Xs[:, k].T, Q, Xs[:, k]])
        J += ca.mtimes([Xs[:, N].T, P, Xs[:, N]])
        for k in range(N):
            J += h * ca.mtimes([Us[:, k].T, R, Us[:, k]])
            g.append(Xs[:, k + 1] - F(Xs[:, k], Us[:, k]))
            lbg += [0] * n
            ubg += [0] * n
        for k in range(1, N + 1):
            g.append(Xs[:, k] - S[k - 1])
            lbg += [-ca.inf] * n
            ubg += list(x_max)
            g.append(Xs[:, k] + S[k - 1])
            lbg += [-v for v in x_max]
            ubg += [ca.inf] * n
        if terminal_box is None:  # the QIH ellipsoid X_N'(P/α)X_N ≤ 1 + s
            g.append(ca.mtimes([Xs[:, N].T, P / alpha, Xs[:, N]]) - T)
            lbg += [-ca.inf]
            ubg += [1.0]
        else:  # the box |X_Nj| ≤ b_j + s
            g.append(Xs[:, N] - T)
            lbg += [-ca.inf] * n
            ubg += list(terminal_box)
            g.append(Xs[:, N] + T)
            lbg += [-v for v in terminal_box]
            ubg += [ca.inf] * n
        J += slack_weight * (ca.sum1(S) + T)
        z = ca.vertcat(ca.vec(Xs), ca.vec(Us), S, T)
        self.n, self.m, self.N = n, m, N
        self.nX = n * (N + 1)
        nz = z.shape[0]
        self.lbz = -np.inf * np.ones(nz)
        self.ubz = np.inf * np.ones(nz)
        self.lbz[self.nX : self.nX + N * m] = -u_max
        self.ubz[self.nX : self.nX + N * m] = u_max
        self.lbz[self.nX + N * m :] = 0.0
        self.lbg, self.ubg = np.array(lbg, float), np.array(ubg, float)
        nlp = {"x": z, "f": J, "g": ca.vertcat(*g), "p": x0}
        opts = {
            "ipopt.print_level": 0,
            "print_time": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": tol,
            "ipopt.warm_start_init_point": "yes",
            "ipopt.mu_init": 1e-3,
        }
        self.solver = ca.nlpsol("solver", "ipopt", nlp, opts)
        self.z = None
        self.lam_x = self.lam_g = None

    def solve(self, x0):
        """(u0 (m,), wall_s, iterations, success), warm-started."""
        n, m, N = self.n, self.m, self.N
        x0 = np.asarray(x0, float)
        args = dict(p=x0, lbx=self.lbz, ubx=self.ubz, lbg=self.lbg, ubg=self.ubg)
        if self.z is None:
            z0 = np.zeros(self.lbz.size)
            z0[: self.nX] = np.tile(x0, N + 1)
            args["x0"] = z0
        else:
            z = self.z.copy()
            Xs = z[: self.nX].reshape(N + 1, n)
            U = z[self.nX : self.nX + N * m].reshape(N, m)
            Xs[:-1] = Xs[1:].copy()
            Xs[0] = x0
            U[:-1] = U[1:].copy()
            z[: self.nX] = Xs.reshape(-1)
            z[self.nX : self.nX + N * m] = U.reshape(-1)
            args.update(x0=z, lam_x0=self.lam_x, lam_g0=self.lam_g)
        t0 = time.perf_counter()
        sol = self.solver(**args)
        wall = time.perf_counter() - t0
        st = self.solver.stats()
        self.z = np.array(sol["x"]).reshape(-1)
        self.lam_x = np.array(sol["lam_x"]).reshape(-1)
        self.lam_g = np.array(sol["lam_g"]).reshape(-1)
        u0 = self.z[self.nX : self.nX + m].copy()
        return u0, wall, int(st.get("iter_count", -1)), bool(st.get("success", False))
