"""Vectorised numpy functions generated from Drake symbolic expressions.

`batch_function(exprs, variables)` turns a list (or matrix) of
`pydrake.symbolic.Expression`s in the given variables into a Python
function of a stacked argument array A (S × len(variables)) that returns
the values for all S rows at once, (S, *shape). The code is written once,
in static single assignment over the expression DAG (every distinct
subexpression is computed once: common subexpressions of f and of its
Jacobian are shared), compiled with `compile`, and uses numpy's ufuncs —
no per-row Python, no AutoDiff at run time.

Why this and not AutoDiff or `Expression.Evaluate`: a user model's RK4
Jacobians are needed on ~80 stacked rows per real-time iteration; row-by-row
AutoDiff costs ~30 µs a row, `Evaluate` more; the generated code costs a
few µs per operation for all rows together (benchmarks/models.py).
"""

import numpy as np
from pydrake.symbolic import Expression, ExpressionKind, Variable

_UNARY = {
    ExpressionKind.Sin: "np.sin",
    ExpressionKind.Cos: "np.cos",
    ExpressionKind.Tan: "np.tan",
    ExpressionKind.Asin: "np.arcsin",
    ExpressionKind.Acos: "np.arccos",
    ExpressionKind.Atan: "np.arctan",
    ExpressionKind.Sinh: "np.sinh",
    ExpressionKind.Cosh: "np.cosh",
    ExpressionKind.Tanh: "np.tanh",
    ExpressionKind.Exp: "np.exp",
    ExpressionKind.Log: "np.log",
    ExpressionKind.Sqrt: "np.sqrt",
    ExpressionKind.Abs: "np.abs",
    ExpressionKind.Ceil: "np.ceil",
    ExpressionKind.Floor: "np.floor",
}
_BINARY = {
    ExpressionKind.Atan2: "np.arctan2",
    ExpressionKind.Min: "np.minimum",
    ExpressionKind.Max: "np.maximum",
}


class UnsupportedExpression(ValueError):
    """An expression kind the generator does not translate (e.g. if-then-else)."""


class SsaWriter:
    """Static single assignment over an expression DAG: every distinct
    subexpression is written once (memoised by its text). `emit` walks the
    DAG; a writer supplies the code of a constant, a variable (its column j)
    and an operation on its arguments' names."""

    def __init__(self, variables):
        self.col = {v.get_id(): i for i, v in enumerate(variables)}
        self.lines = []
        self.memo = {}

    def _new(self, code: str) -> str:
        name = f"t{len(self.lines)}"
        self.lines.append(f"    {name} = {code}")
        return name

    def emit(self, e) -> str:
        """A name (or literal) holding e's value for every row."""
        if isinstance(e, (int, float)):
            return self.constant(float(e))
        if isinstance(e, Variable):
            e = Expression(e)
        kind = e.get_kind()
        if kind == ExpressionKind.Constant:
            return self.constant(float(e.Evaluate()))
        key = e.to_string()
        if key in self.memo:
            return self.memo[key]
        if kind == ExpressionKind.Var:
            _, (var,) = e.Unapply()
            if var.get_id() not in self.col:
                raise UnsupportedExpression(f"unknown variable {var} in {key[:80]}")
            name = self.variable(self.col[var.get_id()])
        else:
            _, args = e.Unapply()
            name = self.operation(kind, [self.emit(a) for a in args], key)
        self.memo[key] = name
        return name

    def constant(self, c: float) -> str:
        return repr(c)

    def variable(self, j: int) -> str:
        return f"A[:, {j}]"

    def operation(self, kind, parts, key) -> str:
        if kind == ExpressionKind.Add:
            # Drake keeps the constant term first, 0.0 when absent
            if parts[0] == "0.0":
                parts = parts[1:]
            code = " + ".join(parts).replace("+ -", "- ")
        elif kind == ExpressionKind.Mul:
            if parts[0] == "1.0":
                parts = parts[1:]
            elif parts[0] == "-1.0":
                parts = ["-" + parts[1], *parts[2:]]
            code = " * ".join(parts)
        elif kind == ExpressionKind.Div:
            code = f"{parts[0]} / {parts[1]}"
        elif kind == ExpressionKind.Pow:
            code = f"{parts[0]} ** {parts[1]}"
        elif kind in _UNARY:
            code = f"{_UNARY[kind]}({parts[0]})"
        elif kind in _BINARY:
            code = f"{_BINARY[kind]}({parts[0]}, {parts[1]})"
        else:
            raise UnsupportedExpression(f"{kind.name} in {key[:80]}")
        return self._new(code)


def batch_function(exprs, variables, name: str = "generated"):
    """f(A) -> array (S, *shape) for an array of Expressions `exprs` of any
    shape in `variables` (A: a float array (S, len(variables)) or
    (len(variables),)).
    Raises UnsupportedExpression for kinds it cannot translate."""
    exprs = np.asarray(exprs, dtype=object)
    shape = exprs.shape
    w = SsaWriter(list(variables))
    outs = [w.emit(e) for e in exprs.reshape(-1)]
    # constant entries come from a template row, filled in one operation
    const = np.zeros(len(outs))
    live = []
    for j, o in enumerate(outs):
        try:
            const[j] = float(o)
        except ValueError:
            live.append((j, o))
    body = [
        "def _f(A):",
        "    single = A.ndim == 1",
        "    if single:",
        "        A = A.reshape(1, -1)",
        "    S = A.shape[0]",
        *w.lines,
        f"    out = np.empty((S, {len(outs)}))",
        "    out[:] = C",
    ]
    for j, o in live:
        body.append(f"    out[:, {j}] = {o}")
    body += [
        f"    out = out.reshape((S,) + {tuple(shape)!r})",
        "    return out[0] if single else out",
    ]
    src = "\n".join(body) + "\n"
    scope = {"np": np, "C": const}
    exec(compile(src, f"<{name}>", "exec"), scope)  # noqa: S102 - our own code
    fn = scope["_f"]
    fn.source = src
    return fn
