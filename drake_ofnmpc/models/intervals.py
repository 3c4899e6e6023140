"""Rigorous interval enclosures of Drake symbolic expressions.

`interval_function(exprs, variables)` turns an array of
`pydrake.symbolic.Expression`s into a function of boxes: given the lower and
upper ends of every variable, (S, k) each, it returns arrays (lo, hi) of
shape (S, *exprs.shape) with lo ≤ e(v) ≤ hi for every point v of each box
(the natural interval extension, docs/theory.md §3.1). Every operation
rounds outward: its result is widened by 4 units in the last place of its
ends (numpy's arithmetic is correctly rounded and its sin, cos, exp, … are
within 1 ulp, so the enclosure survives floating-point round-off). An
operation whose result is not bounded on a box (a division by an interval
that contains 0, log or sqrt of an interval reaching below 0) gives
(−∞, +∞), which no certificate accepts: the enclosure is never wrong, at
worst useless.

Supported: + − × ÷, integer and real powers, sin, cos, tan, exp, log,
sqrt, abs, atan, tanh, sinh, cosh, asin, acos, atan2, min, max. Anything
else raises UnsupportedExpression.
"""

import math

import numpy as np
from pydrake.symbolic import Expression, ExpressionKind

from .codegen import SsaWriter, UnsupportedExpression

_ULP = 4.0 * np.finfo(float).eps
_TINY = 4.0 * np.finfo(float).tiny
_INF = math.inf


def _out(lo, hi):
    """[lo, hi] widened outward by 4 ulp (NaN ends become infinite)."""
    with np.errstate(invalid="ignore", over="ignore"):  # ∞ − ∞: NaN, then ∞
        lo = np.where(np.isnan(lo), -_INF, lo - (np.abs(lo) * _ULP + _TINY))
        hi = np.where(np.isnan(hi), _INF, hi + (np.abs(hi) * _ULP + _TINY))
    return lo, hi


def _point(c, S):
    c = float(c)
    return np.full(S, c), np.full(S, c)


def _add(*xs):
    lo = sum(x[0] for x in xs)
    hi = sum(x[1] for x in xs)
    return _out(lo, hi)


def _mul2(a, b):
    with np.errstate(
        invalid="ignore", over="ignore"
    ):  # 0·∞ is NaN: made infinite by _out
        p = np.stack([a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]])
    return _out(p.min(axis=0), p.max(axis=0))


def _mul(*xs):
    r = xs[0]
    for x in xs[1:]:
        r = _mul2(r, x)
    return r


def _recip(b):
    zero = (b[0] <= 0.0) & (b[1] >= 0.0)
    with np.errstate(divide="ignore"):
        lo = np.where(zero, -_INF, 1.0 / b[1])
        hi = np.where(zero, _INF, 1.0 / b[0])
    return _out(lo, hi)


def _div(a, b):
    return _mul2(a, _recip(b))


def _sqr(a):
    lo = np.where((a[0] <= 0) & (a[1] >= 0), 0.0, np.minimum(a[0] ** 2, a[1] ** 2))
    return _out(lo, np.maximum(a[0] ** 2, a[1] ** 2))


def _ipow(a, k: int):
    if k == 0:
        return _point(1.0, a[0].shape[0])
    if k < 0:
        return _recip(_ipow(a, -k))
    if k % 2 == 0:
        return _ipow(_sqr(a), k // 2) if k > 2 else _sqr(a)
    # odd powers are increasing
    return _out(a[0] ** k, a[1] ** k)


def _monotone(fn, a, increasing=True, domain=(-_INF, _INF)):
    bad = (a[0] < domain[0]) | (a[1] > domain[1])
    with np.errstate(all="ignore"):
        x = fn(np.clip(a[0], *domain))
        y = fn(np.clip(a[1], *domain))
    lo, hi = (x, y) if increasing else (y, x)
    return _out(np.where(bad, -_INF, lo), np.where(bad, _INF, hi))


def _exp(a):
    return _monotone(np.exp, a)


def _log(a):
    return _monotone(np.log, a, domain=(0.0, _INF))


def _sqrt(a):
    return _monotone(np.sqrt, a, domain=(0.0, _INF))


def _pow(a, b):
    if np.all(b[0] == b[1]):
        k = b[0][0]
        if np.all(b[0] == k) and float(k).is_integer():
            return _ipow(a, int(k))
    # a^b = exp(b log a) for a > 0
    return _exp(_mul2(b, _log(a)))


def _contains(a, points, period):
    """Whether [a0, a1] holds some points + k·period (vectorised)."""
    k = np.ceil((a[0] - points) / period)
    return points + k * period <= a[1]


def _sin(a):
    wide = ~((a[1] - a[0]) < 2 * math.pi)
    with np.errstate(invalid="ignore"):
        s0, s1 = np.sin(a[0]), np.sin(a[1])
        top = _contains(a, math.pi / 2, 2 * math.pi)
        bottom = _contains(a, -math.pi / 2, 2 * math.pi)
    lo = np.where(bottom | wide, -1.0, np.minimum(s0, s1))
    hi = np.where(top | wide, 1.0, np.maximum(s0, s1))
    lo, hi = _out(lo, hi)
    return np.maximum(lo, -1.0), np.minimum(hi, 1.0)


def _cos(a):
    return _sin(_add(a, _point(math.pi / 2, a[0].shape[0])))


def _tan(a):
    pole = _contains(a, math.pi / 2, math.pi) | ~((a[1] - a[0]) < math.pi)
    with np.errstate(all="ignore"):
        lo, hi = np.tan(a[0]), np.tan(a[1])
    return _out(np.where(pole, -_INF, lo), np.where(pole, _INF, hi))


def _abs(a):
    near = np.minimum(np.abs(a[0]), np.abs(a[1]))
    lo = np.where((a[0] <= 0) & (a[1] >= 0), 0.0, near)
    lo, hi = _out(lo, np.maximum(np.abs(a[0]), np.abs(a[1])))
    return np.maximum(lo, 0.0), hi


def _cosh(a):
    with np.errstate(over="ignore"):
        return _cosh_ends(a)


def _cosh_ends(a):
    lo = np.where((a[0] <= 0) & (a[1] >= 0), 1.0, np.cosh(np.minimum(-a[1], a[0])))
    lo = np.where((a[0] > 0), np.cosh(a[0]), lo)
    lo = np.where((a[1] < 0), np.cosh(a[1]), lo)
    with np.errstate(over="ignore"):
        return _out(lo, np.maximum(np.cosh(a[0]), np.cosh(a[1])))


def _atan2(y, x):
    # bounded by ±π everywhere; exact ends only when x > 0 throughout
    S = y[0].shape[0]
    lo, hi = np.full(S, -math.pi), np.full(S, math.pi)
    right = x[0] > 0
    with np.errstate(all="ignore"):
        c = np.stack(
            [
                np.arctan2(y[0], x[0]),
                np.arctan2(y[0], x[1]),
                np.arctan2(y[1], x[0]),
                np.arctan2(y[1], x[1]),
            ]
        )
    lo = np.where(right, c.min(axis=0), lo)
    hi = np.where(right, c.max(axis=0), hi)
    return _out(lo, hi)


_UNARY = {
    ExpressionKind.Sin: _sin,
    ExpressionKind.Cos: _cos,
    ExpressionKind.Tan: _tan,
    ExpressionKind.Exp: _exp,
    ExpressionKind.Log: _log,
    ExpressionKind.Sqrt: _sqrt,
    ExpressionKind.Abs: _abs,
    ExpressionKind.Cosh: _cosh,
    ExpressionKind.Atan: lambda a: _monotone(np.arctan, a),
    ExpressionKind.Tanh: lambda a: _monotone(np.tanh, a),
    ExpressionKind.Sinh: lambda a: _monotone(np.sinh, a),
    ExpressionKind.Asin: lambda a: _monotone(np.arcsin, a, domain=(-1.0, 1.0)),
    ExpressionKind.Acos: lambda a: _monotone(
        np.arccos, a, increasing=False, domain=(-1.0, 1.0)
    ),
}
_BINARY = {
    ExpressionKind.Atan2: _atan2,
    ExpressionKind.Min: lambda a, b: (np.minimum(a[0], b[0]), np.minimum(a[1], b[1])),
    ExpressionKind.Max: lambda a, b: (np.maximum(a[0], b[0]), np.maximum(a[1], b[1])),
    ExpressionKind.Pow: _pow,
    ExpressionKind.Div: _div,
}
OPERATIONS = {**_UNARY, **_BINARY, "add": _add, "mul": _mul}


class _Writer(SsaWriter):
    """The code generator's SSA walk, one interval operation per distinct
    subexpression."""

    def constant(self, c: float) -> str:
        return self._new(f"_point({c!r}, S)")

    def variable(self, j: int) -> str:
        return self._new(f"(LO[:, {j}], HI[:, {j}])")

    def operation(self, kind, parts, key) -> str:
        if kind == ExpressionKind.Add:
            return self._new(f"OPS['add']({', '.join(parts)})")
        if kind == ExpressionKind.Mul:
            return self._new(f"OPS['mul']({', '.join(parts)})")
        if kind in OPERATIONS:
            return self._new(f"OPS[K.{kind.name}]({', '.join(parts)})")
        raise UnsupportedExpression(f"{kind.name} in {key[:80]}")


def interval_function(exprs, variables, name: str = "interval"):
    """(LO, HI) -> (lo, hi): enclosures of `exprs` (any shape) over the boxes
    LO ≤ v ≤ HI, each (S, len(variables)) or (len(variables),).
    Raises UnsupportedExpression for kinds it cannot enclose."""
    exprs = np.asarray(exprs, dtype=object)
    shape = exprs.shape
    w = _Writer(list(variables))
    body_outs = []
    pre = []
    for e in exprs.reshape(-1):
        if isinstance(e, (int, float)):
            e = Expression(float(e))
        body_outs.append(w.emit(e))
    body = [
        "def _f(LO, HI):",
        "    single = LO.ndim == 1",
        "    LO = np.atleast_2d(np.asarray(LO, float))",
        "    HI = np.atleast_2d(np.asarray(HI, float))",
        "    S = LO.shape[0]",
        *pre,
        *w.lines,
        f"    lo = np.empty((S, {len(body_outs)}))",
        f"    hi = np.empty((S, {len(body_outs)}))",
    ]
    for j, o in enumerate(body_outs):
        body.append(f"    lo[:, {j}], hi[:, {j}] = {o}")
    body += [
        f"    lo = lo.reshape((S,) + {tuple(shape)!r})",
        f"    hi = hi.reshape((S,) + {tuple(shape)!r})",
        "    return (lo[0], hi[0]) if single else (lo, hi)",
    ]
    src = "\n".join(body) + "\n"
    scope = {"np": np, "OPS": OPERATIONS, "K": ExpressionKind, "_point": _point}
    exec(compile(src, f"<{name}>", "exec"), scope)  # noqa: S102 - our own code
    fn = scope["_f"]
    fn.source = src
    return fn
