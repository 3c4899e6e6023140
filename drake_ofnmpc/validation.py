"""One validation layer for every entry point (YAML, ``--set``, Python).

Every check raises a `ValueError` whose message names the parameter
(``owner.name``), shows its value (truncated: user data is never embedded
unbounded) and says what is allowed. bool is never accepted as a number,
strings are never accepted as numbers (the YAML loaders turn ``1e-4`` into a
float before this layer sees it).

Limits (docs/limits.md states them for users): magnitudes that would
overflow the model or make the simulation meaningless are refused with the
limit named, so that no finite input can reach a non-finite state inside
Drake, where a failure aborts the process instead of raising.
"""

import math
import numbers

import numpy as np

MAX_MAGNITUDE = 1.0e6
"""Largest |value| of a state, parameter, bound, weight or disturbance."""
MAX_NOISE_STD = 10.0
"""Largest measurement-noise standard deviation [rad]."""
MAX_HORIZON_NODES = 200
"""Largest N (input intervals of the horizon): the first (cold) solve at
N = 200 takes ~1 s on a 2-core x86-64 machine, at N = 400 ~7 s, and one
controller sample cannot be interrupted by the wall-clock limit."""
MAX_RK4_STEPS = 10_000
"""Largest N × rk4_substeps (RK4 steps of one prediction)."""
MAX_SAMPLES = 1_000_000
"""Largest duration/δ (controller samples of one run)."""
MAX_NOISE_SAMPLES = 10_000_000
"""Largest duration/noise_period (measurement-noise samples of one run)."""
MAX_SEED = 2**32 - 1
"""Largest seed (Drake's RandomGenerator takes 32-bit seeds)."""
MIN_OBSERVER_E = 1.0e-4
"""Smallest high-gain parameter e (the EHGO gain β3/e^(r+1) stays ≤ 1e12·β3)."""
MAX_YAML_NODES = 100_000
"""Largest number of values in a scenario file, aliases counted expanded."""

_REPR_LIMIT = 60


def show(value) -> str:
    """repr(value), truncated to a bounded length."""
    try:
        text = repr(value)
    except Exception:  # a hostile __repr__
        text = f"<{type(value).__name__}>"
    if len(text) > _REPR_LIMIT:
        text = text[: _REPR_LIMIT - 3] + "..."
    return text


def _fail(owner, name, value, allowed) -> ValueError:
    where = f"{owner}.{name}" if owner else name
    return ValueError(f"{where} = {show(value)}: {allowed}")


def is_number(value) -> bool:
    """A real number that is not a bool (numpy scalars included)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def number(
    owner,
    name,
    value,
    lo=-math.inf,
    hi=math.inf,
    lo_open=False,
    hi_open=False,
    allow_inf=False,
) -> float:
    """float(value) if it is a finite number in the interval, else a
    ValueError naming it. allow_inf: +inf is accepted (e.g. "no saturation")."""
    lb = "(" if lo_open else "["
    rb = ")" if hi_open else "]"
    allowed = (
        f"must be a {'' if allow_inf else 'finite '}number in {lb}{lo:g}, {hi:g}{rb}"
    )
    if not is_number(value):
        raise _fail(owner, name, value, allowed)
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and not (allow_inf and v > 0)):
        raise _fail(owner, name, value, allowed)
    if math.isinf(v):
        return v
    if v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi):
        raise _fail(owner, name, value, allowed)
    return v


def positive(owner, name, value, hi=MAX_MAGNITUDE, allow_inf=False) -> float:
    """A finite number in (0, hi]."""
    return number(owner, name, value, 0.0, hi, lo_open=True, allow_inf=allow_inf)


def integer(owner, name, value, lo=0, hi=None) -> int:
    """An int (not a bool) in [lo, hi]."""
    allowed = f"must be an integer in [{lo}, {hi if hi is not None else '∞'}]"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise _fail(owner, name, value, allowed)
    v = int(value)
    if v < lo or (hi is not None and v > hi):
        raise _fail(owner, name, value, allowed)
    return v


def flag(owner, name, value) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise _fail(owner, name, value, "must be true or false")
    return bool(value)


def choice(owner, name, value, options) -> str:
    if not isinstance(value, str) or value not in options:
        raise _fail(owner, name, value, f"must be one of {', '.join(options)}")
    return value


def text(owner, name, value, max_len=200) -> str:
    if not isinstance(value, str) or not value or len(value) > max_len:
        raise _fail(
            owner, name, value, f"must be a non-empty string of ≤ {max_len} characters"
        )
    return value


def _numeric_array(owner, name, value, what):
    try:
        arr = np.array(value, dtype=object)
    except Exception:
        raise _fail(owner, name, value, f"must be {what}") from None
    flat = arr.reshape(-1) if arr.ndim else [arr.item()]
    if arr.ndim and arr.size and any(not is_number(v) for v in flat):
        raise _fail(owner, name, value, f"must be {what}")
    if not arr.ndim and not is_number(arr.item()):
        raise _fail(owner, name, value, f"must be {what}")
    return np.array(arr, dtype=float)


def vector(
    owner,
    name,
    value,
    n=None,
    positive=False,
    max_abs=MAX_MAGNITUDE,
    min_positive=0.0,
) -> np.ndarray:
    """A 1-D list of finite numbers (length n if given), each ≤ max_abs in
    magnitude (and > min_positive if `positive`)."""
    v = _numeric_array(owner, name, value, "a list of numbers").reshape(-1)
    if n is not None and v.size != n:
        raise _fail(owner, name, value, f"must have {n} entries, not {v.size}")
    if not np.all(np.isfinite(v)):
        raise _fail(owner, name, value, "entries must be finite")
    if np.any(np.abs(v) > max_abs):
        raise _fail(owner, name, value, f"entries must be ≤ {max_abs:g} in magnitude")
    if positive and np.any(v <= min_positive):
        raise _fail(owner, name, value, f"entries must be > {min_positive:g}")
    return v


def matrix(owner, name, value, n=None, definite=None, max_abs=MAX_MAGNITUDE):
    """A square symmetric matrix of finite numbers (n × n if given).
    definite: None, 'semi' (positive semidefinite) or 'positive'."""
    M = _numeric_array(owner, name, value, "a matrix of numbers (a list of rows)")
    if M.ndim == 0:
        M = M.reshape(1, 1)
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise _fail(owner, name, value, f"has shape {M.shape}: must be square")
    if n is not None and M.shape != (n, n):
        raise _fail(owner, name, value, f"has shape {M.shape}: must be ({n}, {n})")
    if not np.all(np.isfinite(M)):
        raise _fail(owner, name, value, "entries must be finite")
    if np.any(np.abs(M) > max_abs):
        raise _fail(owner, name, value, f"entries must be ≤ {max_abs:g} in magnitude")
    scale = max(1.0, float(np.abs(M).max(initial=0.0)))
    if not np.allclose(M, M.T, rtol=0, atol=1e-12 * scale):
        raise _fail(owner, name, value, "must be symmetric")
    if definite is not None and M.size:
        lam = np.linalg.eigvalsh(0.5 * (M + M.T))
        if definite == "semi" and lam.min() < -1e-12 * scale:
            raise _fail(owner, name, value, "must be positive semidefinite")
        if definite == "positive" and lam.min() <= 1e-12 * scale:
            raise _fail(owner, name, value, "must be positive definite")
    return M


def hurwitz(owner, name, value, n) -> np.ndarray:
    """Coefficients c of s^n + c1 s^(n-1) + ... + cn, all roots in Re s < 0."""
    c = vector(owner, name, value, n)
    roots = np.roots(np.concatenate([[1.0], c]))
    if not np.all(roots.real < 0):
        worst = roots[np.argmax(roots.real)]
        raise _fail(
            owner,
            name,
            value,
            f"s^{n} + ... must be Hurwitz (a root at {worst.real + 0.0:.3g}"
            f"{worst.imag:+.3g}j has Re ≥ 0)",
        )
    return c


_NAME_COUNTS: dict[str, int] = {}


def system_name(owner, name, base: str) -> str:
    """`name` checked, or (None) a default unique in the process: base,
    base_1, base_2, ... — two systems built with default names can share
    a Diagram (Drake aborts the process on duplicate names)."""
    if name is not None:
        return text(owner, "name", name)
    k = _NAME_COUNTS.get(base, 0)
    _NAME_COUNTS[base] = k + 1
    return base if k == 0 else f"{base}_{k}"


def count_nodes(data, limit=MAX_YAML_NODES) -> int:
    """Number of values in nested lists/dicts, aliases counted once per use
    (so a YAML alias bomb is measured as it would expand); stops and raises
    a ValueError past `limit`."""
    count = 0
    stack = [data]
    while stack:
        node = stack.pop()
        count += 1
        if count > limit:
            raise ValueError(
                f"scenario data has more than {limit} values (aliases expanded): "
                "refused"
            )
        if isinstance(node, dict):
            stack.extend(node.keys())
            stack.extend(node.values())
        elif isinstance(node, (list, tuple)):
            stack.extend(node)
    return count


def in_window(t: float, start: float, end: float) -> bool:
    """t ∈ [start, end) (end ≤ start: never), tolerant to the round-off of
    sample times."""
    eps = 1e-9
    return start - eps <= t < end - eps


def params_or_default(owner: str, params, cls):
    """`params` validated (`cls.validate`), or `cls()` for None; a
    ValueError naming `owner` for anything that is not a `cls`."""
    if params is None:
        return cls()
    if not isinstance(params, cls):
        raise ValueError(
            f"{owner}: params must be a {cls.__name__}, got {type(params).__name__}"
        )
    params.validate()
    return params


def input_bounds(owner, u_max, m, u_lower=None, u_upper=None):
    """(lower, upper), arrays of the m inputs' bounds: `u_lower`/`u_upper`
    (per channel) where given, else ∓u_max. Each channel's bounds must be
    finite, within MAX_MAGNITUDE, and hold the origin strictly inside
    (lower < 0 < upper: u = 0 at the equilibrium, which the terminal
    ingredients need)."""
    u_max = number(owner, "u_max", u_max, 1e-6, MAX_MAGNITUDE)
    lo = np.full(m, -u_max) if u_lower is None else vector(owner, "u_lower", u_lower, m)
    hi = np.full(m, u_max) if u_upper is None else vector(owner, "u_upper", u_upper, m)
    for name, ok in (("u_lower", lo <= -1e-6), ("u_upper", hi >= 1e-6)):
        if not ok.all():
            given = u_lower if name == "u_lower" else u_upper
            raise _fail(
                owner,
                name,
                given,
                f"must be {'< 0' if name == 'u_lower' else '> 0'} in every channel "
                "(the origin, u = 0, must lie strictly inside the input bounds)",
            )
    return lo.astype(float), hi.astype(float)


def state_bounds(owner, n, x_max=None, x_lower=None, x_upper=None):
    """(lower, upper) of the n state components at nodes 1 … N, or
    (None, None) for none: `x_lower`/`x_upper` where given (±inf: that side
    unbounded), else ∓x_max. The origin must lie strictly inside (every
    lower < 0 < every upper), as for the inputs."""
    if x_max is None and x_lower is None and x_upper is None:
        return None, None
    if x_max is not None:
        sym = vector(owner, "x_max", x_max, n, positive=True, min_positive=1e-6)
    else:
        sym = np.full(n, math.inf)
    out = []
    for name, given, default, sign in (
        ("x_lower", x_lower, -sym, -1.0),
        ("x_upper", x_upper, sym, 1.0),
    ):
        if given is None:
            out.append(np.asarray(default, float))
            continue
        v = _numeric_array(owner, name, given, "a list of numbers").reshape(-1)
        if v.size != n:
            raise _fail(owner, name, given, f"must have {n} entries, not {v.size}")
        if np.isnan(v).any():
            raise _fail(owner, name, given, "entries must not be NaN")
        finite = np.isfinite(v)
        if (np.abs(v[finite]) > MAX_MAGNITUDE).any():
            raise _fail(
                owner,
                name,
                given,
                f"entries must be ≤ {MAX_MAGNITUDE:g} in magnitude",
            )
        if not (sign * v >= 1e-6).all():
            raise _fail(
                owner,
                name,
                given,
                f"must be {'< 0' if sign < 0 else '> 0'} (or {'-' if sign < 0 else ''}"
                "inf: unbounded) in every component (the origin must lie strictly "
                "inside the state bounds)",
            )
        out.append(v)
    return out[0], out[1]


def index_set(owner, name, value, n) -> tuple:
    """A list of distinct integer indices in 0 … n − 1, as a sorted tuple."""
    allowed = f"must be a list of distinct indices in 0 … {n - 1}"
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise _fail(owner, name, value, allowed)
    idx = list(value)
    if not all(is_number(i) and float(i).is_integer() for i in idx):
        raise _fail(owner, name, idx, allowed)
    idx = [int(i) for i in idx]
    if any(not 0 <= i < n for i in idx) or len(set(idx)) != len(idx):
        raise _fail(owner, name, idx, allowed)
    return tuple(sorted(idx))


def weights(owner, name, value, n, zero_ok=False, hi=1e8) -> np.ndarray:
    """One number or n numbers, each > 0 (≥ 0 if zero_ok) and ≤ hi, as n."""
    if is_number(value):
        w = np.full(n, float(value))
    else:
        w = _numeric_array(owner, name, value, "a number or a list").reshape(-1)
        if w.size != n:
            raise _fail(owner, name, value, f"must have {n} entries, not {w.size}")
    if (
        not np.isfinite(w).all()
        or (w > hi).any()
        or ((w < 0).any() if zero_ok else (w <= 0).any())
    ):
        raise _fail(
            owner,
            name,
            value,
            f"entries must be {'≥ 0' if zero_ok else '> 0'} and ≤ {hi:g}",
        )
    return w


def refuse(owner, name, value, allowed) -> ValueError:
    """The ValueError of this layer: `owner.name = value: allowed`."""
    return _fail(owner, name, value, allowed)
