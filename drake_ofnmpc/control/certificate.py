"""A certified terminal level α, a falsifier beside it (docs/theory.md §3.1).

With K, κ, P, A_K = A − BK from `terminal.py` and φ(X) = f(X, −KX) − A_K X,
the terminal region Ω_a = {X : X'PX ≤ a} is admissible when

  (L) |c_i'X| ≤ d_i on Ω_a for every linear row (the input rows K_i with
      the channel's bound, the state bounds): max_{Ω_a} |c'X| = √(a c'P⁻¹c),
      so a ≤ α_lin = min_i d_i² / (c_i'P⁻¹c_i), in closed form;
  (D) X'Pφ(X) ≤ κ X'PX on Ω_a (the decrease condition).

`certify` proves (D) on Ω_a by a Taylor expansion of φ about the origin with
a rigorous remainder:

  φ_k(X) = ½ D²φ_k(0)[X]² + ⅙ D³φ_k(0)[X]³ + R_k(X),
  R_k(X) = ∫₀¹ (1−t)³/6 · D⁴φ_k(tX)[X]⁴ dt,

for each component k where φ is not identically zero (φ(0) = 0 and
∇φ(0) = 0 exactly, up to the round-off of A_K, which is carried as a
linear term). The derivatives are symbolic (Drake's `Differentiate` of the
model's own expressions); D⁴φ_k is enclosed by outward-rounded interval
arithmetic (`models/intervals.py`) over sub-boxes covering the projection of
Ω_a onto the variables φ depends on (sub-boxes that provably miss it are
dropped), so tX ∈ Ω_a for t ∈ [0, 1] stays inside the enclosure. With
y = L'X (P = LL', ‖y‖² = X'PX) each term is bounded on the ellipsoid:

  cubic     |Σ_k (PX)_k ½D²φ_k(0)[X]²| ≤ c̄ ‖y‖³   (Cauchy–Schwarz in y)
  quartic   Σ_k (PX)_k ⅙D³φ_k(0)[X]³ ≤ q̄ ‖y‖⁴     (q̄ = λ_max of the
            symmetrised 4-tensor as an n²×n² matrix in y⊗y)
  remainder |Σ_k (PX)_k R_k(X)| ≤ Σ_k √P_kk · λ_k/24 · ‖y‖⁵, λ_k the
            largest eigenvalue over sign patterns s of
            (S⊗S) D̄_k (S⊗S) in y⊗y, D̄_k = max |D⁴φ_k| on the enclosure,

so X'Pφ/X'PX ≤ B(a) = ℓ + c̄√a + q̄a + ρ̄(a)a^{3/2} on Ω_a, and (D) holds if
B(a) ≤ κ. α_cert is the largest a ≤ α_lin so certified (bisection; every
tested level is itself a proof). `recheck` verifies a stored certificate
without this code path: from the user's f evaluated in floats it checks
(L) in closed form through an eigendecomposition, each bound of the chain
and (D) itself at sampled states of Ω_α.

`falsify` is the opposite bound: a multi-start local maximisation (scipy
L-BFGS-B) of X'Pφ/X'PX − κ over the boundary of Ω_a at a sequence of
levels; α_fals is the smallest level at which it finds a violation of (D)
(or α_lin). Sampling (`terminal.alpha_nonlinear_sampled`) is the quick third
estimate.
"""

import dataclasses
import itertools
import math
import time

import numpy as np

from ..models.codegen import UnsupportedExpression
from ..models.intervals import interval_function

MAX_DERIVATIVES = 12000
"""Symbolic derivatives (orders 2…5 of the non-linear components of φ)
above which the certificate declines: the two-link arm needs 910 (~3 s);
a component in 12 variables alone needs 6175."""
BOX_BUDGET = 4096
"""Sub-boxes per level for the enclosure of D⁴φ (vectorised in one call)."""
SIGN_PATTERN_LIMIT = 12
"""Variables of φ beyond which the remainder's sign patterns (2^(d−1)) are
replaced by the coarser entrywise bound."""
REL_TOL = 1e-2
"""Bisection stops when the certified and the failed level are this close
(relative): α_cert is within 1 % of the largest level the bound proves."""
MARGIN = 1e-9
"""Relative margin: B(a) ≤ κ(1 − MARGIN) (covers the eigen-solver's
round-off on the small matrices of the bound)."""


class CertificateUnavailable(ValueError):
    """The model has no symbolic expressions to certify from, or uses an
    operation the interval enclosure does not support."""


@dataclasses.dataclass
class TerminalCertificate:
    """A proof that Ω_α is admissible (docs/theory.md §3.1)."""

    method: str
    """'taylor-interval' (the expansion of docs/theory.md §3.1)."""
    order: int
    """Order of the remainder: φ's Taylor polynomial has degree order − 1."""
    alpha: float
    """α_cert: (L) and (D) hold on {X'PX ≤ alpha}."""
    alpha_linear: float
    """Largest level at which (L) holds (closed form)."""
    binding: str
    """'input/state bounds' or 'decrease condition' (which one sets alpha)."""
    bound: dict
    """The terms of B(alpha) (linear round-off, each polynomial degree of
    X'Pφ, the remainder), their total and κ."""
    variables: list
    """Indices Z of the state entries φ depends on."""
    components: list
    """Indices k of the non-linear components of φ."""
    poly: dict
    """degree o -> D^oφ_k(0)/o! for k in components, (len(components), n, …, n)."""
    remainder_bound: np.ndarray
    """max |D^order φ_k| on the enclosure at alpha, (len(components), d, …, d)
    over Z."""
    boxes: int
    """Sub-boxes kept in the enclosure at alpha."""
    levels_tested: int
    """Levels at which the bound was evaluated (each one a proof or not)."""
    solve_time_s: float
    """Wall time of the certificate [s]."""


# -- linear rows ----------------------------------------------------------


def linear_rows(K, u_sym, x_max):
    """The rows c'X of (L) with their bounds d: the input channels K_i
    (|K_i X| ≤ u_sym_i) and the state bounds |X_j| ≤ x_max_j."""
    n = K.shape[1]
    rows, bounds, names = [], [], []
    for i in range(K.shape[0]):
        rows.append(np.asarray(K[i], float))
        bounds.append(float(u_sym[i]))
        names.append(f"input {i}")
    if x_max is not None:
        for j, b in enumerate(np.asarray(x_max, float).reshape(n)):
            e = np.zeros(n)
            e[j] = 1.0
            rows.append(e)
            bounds.append(float(b))
            names.append(f"state {j}")
    return rows, bounds, names


def alpha_linear_closed_form(P, rows, bounds) -> float:
    """min_i d_i² / (c_i'P⁻¹c_i): the largest a with max_{Ω_a}|c_i'X| ≤ d_i."""
    Pinv = np.linalg.inv(P)
    best = math.inf
    for c, d in zip(rows, bounds):
        s = float(c @ Pinv @ c)
        if s > 0:
            best = min(best, d * d / s)
    return best


# -- the symbolic Taylor data ---------------------------------------------


def _symbolic(model):
    """(f_expr, X variables, U variables) of a PredictionModel."""
    try:
        return model.symbolic_dynamics()
    except ValueError as err:
        raise CertificateUnavailable(
            f"the model's f cannot be evaluated on Drake symbolic scalars ({err}): "
            "the certificate differentiates f symbolically; give the model as a "
            "SystemModel, or set controller.terminal_alpha to 'falsified', "
            "'sampled' or a number"
        ) from None


class _Taylor:
    """φ's expansion data: the Taylor coefficients at the origin up to
    degree order − 1 and the interval enclosure of D^order φ, built once per
    (model, K, A_K)."""

    def __init__(self, model, K, A_K, order=5):
        from pydrake.symbolic import Expression

        f_expr, Xv, Uv = _symbolic(model)
        n = len(Xv)
        self.n, self.order = n, order
        X = np.array([Expression(v) for v in Xv])
        with np.errstate(all="ignore"):  # numpy's object loops warn spuriously
            uK = -np.asarray(K, float) @ X
        sub = {u: e for u, e in zip(Uv, uK)}
        phi = []
        for k in range(n):
            e = f_expr[k].Substitute(sub) if sub else f_expr[k]
            lin = sum(float(A_K[k, j]) * X[j] for j in range(n))
            phi.append(e - lin)
        self.components, self.linear_residual = [], np.zeros((n, n))
        dep = set()
        idx = {v.get_id(): j for j, v in enumerate(Xv)}
        derivs = {}
        total = 0  # symbolic derivatives to take
        zero = {v: 0.0 for v in Xv}
        for k in range(n):
            vars_k = sorted(idx[v.get_id()] for v in phi[k].GetVariables())
            first = {j: phi[k].Differentiate(Xv[j]) for j in vars_k}
            for j in vars_k:  # the linear part of φ_k is only round-off of A_K
                self.linear_residual[k, j] = first[j].Evaluate(zero)
            value0 = phi[k].Evaluate(zero) if vars_k else float(phi[k].Evaluate())
            if value0 != 0.0:
                raise CertificateUnavailable(
                    f"φ_{k}(0) = f_{k}(0, 0) = {value0:.3g} is not exactly zero in "
                    "floating point: the origin is not an equilibrium of the model "
                    "as written, and no level satisfies the decrease condition"
                )
            if all(first[j].GetVariables().size() == 0 for j in vars_k):
                continue  # φ_k is linear: only round-off, in linear_residual
            self.components.append(k)
            dep.update(vars_k)
            count = sum(math.comb(len(vars_k) + o - 1, o) for o in range(2, order + 1))
            total += count
            if total > MAX_DERIVATIVES:
                raise CertificateUnavailable(
                    f"φ_{k} depends on {len(vars_k)} state entries: the certificate "
                    f"would differentiate it {count} times (more than "
                    f"{MAX_DERIVATIVES} derivatives in all, minutes of symbolic "
                    "work); set controller.terminal_alpha to 'falsified', "
                    "'sampled' or a number"
                )
            memo = {(j,): first[j] for j in vars_k}
            for o in range(2, order + 1):
                for c in itertools.combinations_with_replacement(vars_k, o):
                    memo[c] = memo[c[:-1]].Differentiate(Xv[c[-1]])
            derivs[k] = memo
        self.variables = sorted(dep)
        self.poly = {
            o: np.zeros((len(self.components),) + (n,) * o) for o in range(2, order)
        }
        self.top_index, top = [], []
        fact = [math.factorial(o) for o in range(order + 1)]
        for a, k in enumerate(self.components):
            for key, e in derivs[k].items():
                o = len(key)
                if 2 <= o < order:
                    v = e.Evaluate(zero) / fact[o]
                    for p in set(itertools.permutations(key)):
                        self.poly[o][(a, *p)] = v
                elif o == order:
                    self.top_index.append((a, key))
                    top.append(e)
        self.top = None
        if top:
            try:
                self.top = interval_function(np.array(top, dtype=object), Xv, "dk")
            except UnsupportedExpression as err:
                raise CertificateUnavailable(
                    f"the interval enclosure does not support an operation of f "
                    f"({err}); set controller.terminal_alpha to 'falsified', "
                    "'sampled' or a number"
                ) from None

    def top_enclosure(self, P, a, budget=BOX_BUDGET):
        """max |D^order φ_k| over sub-boxes covering the projection of Ω_a
        onto the variables Z of φ: (components, d, …, d) on Z, and the
        number of boxes kept."""
        n, Z, o = self.n, self.variables, self.order
        d = len(Z)
        out = np.zeros((len(self.components),) + (d,) * o)
        if self.top is None or not Z:
            return out, 0
        Pz = np.linalg.inv(P)[np.ix_(Z, Z)]
        S = np.linalg.inv(Pz)
        S = 0.5 * (S + S.T)
        rho = np.sqrt(a * np.diag(Pz)) * (1 + 1e-12) + 1e-300
        s = max(1, int(math.floor(budget ** (1.0 / d) + 1e-9)))
        edges = [np.linspace(-r, r, s + 1) for r in rho]
        cells = np.array(list(itertools.product(range(s), repeat=d)))
        lo = np.column_stack([edges[j][cells[:, j]] for j in range(d)])
        hi = np.column_stack([edges[j][cells[:, j] + 1] for j in range(d)])
        keep = _may_meet_ellipsoid(S, a, lo, hi)
        lo, hi = lo[keep], hi[keep]
        LO = np.zeros((lo.shape[0], n))
        HI = np.zeros((lo.shape[0], n))
        LO[:, Z] = lo
        HI[:, Z] = hi
        elo, ehi = self.top(LO, HI)
        mag = np.maximum(np.abs(elo), np.abs(ehi)).max(axis=0)
        where = {j: i for i, j in enumerate(Z)}
        for (comp, key), v in zip(self.top_index, mag):
            for p in set(itertools.permutations(key)):
                out[(comp, *[where[j] for j in p])] = v
        return out, int(lo.shape[0])


def _may_meet_ellipsoid(S, a, lo, hi):
    """False where the box [lo, hi] provably misses {z'Sz ≤ a}: for any y,
    z'Sz ≥ 2y'z − y'S⁻¹y; with y = S z̄ (z̄ a point of the box near the
    origin, from projected gradient steps) the box's minimum of the right
    side is a lower bound of z'Sz over the box."""
    z = np.clip(0.0, lo, hi)
    step = 1.0 / max(np.linalg.eigvalsh(S).max(), 1e-300)
    for _ in range(30):
        z = np.clip(z - step * z @ S, lo, hi)
    y = z @ S
    lin = np.minimum(2 * y * lo, 2 * y * hi).sum(axis=1)
    bound = lin - np.einsum("ij,jk,ik->i", z, S, z)
    return bound <= a * (1 + 1e-9)


# -- the search over levels ----------------------------------------------


def _level_search(top, holds, rel_tol, floor=1e-15):
    """(lo, its data, hi, its data) for a test holds(a) -> (bool, data) that
    failed at `top`: levels top·10⁻ᵏ downwards until one holds, then
    geometric bisection until hi/lo ≤ 1 + rel_tol; lo = 0 (data None) if
    none holds above top·floor."""
    lo, lo_data, hi, hi_data = 0.0, None, top, None
    a = top
    while a > top * floor:
        a *= 0.1
        good, d = holds(a)
        if good:
            lo, lo_data = a, d
            break
        hi, hi_data = a, d
    while lo > 0 and hi / lo > 1 + rel_tol:
        mid = math.sqrt(lo * hi)
        good, d = holds(mid)
        if good:
            lo, lo_data = mid, d
        else:
            hi, hi_data = mid, d
    return lo, lo_data, hi, hi_data


def _negate(result):
    flag, data = result
    return not flag, data


# -- the bound B(a) -------------------------------------------------------


def _to_y(T, Mt):
    """The tensor T[X, …, X] as a tensor in y, X = Mt y (every index)."""
    for _ in range(T.ndim):
        T = np.tensordot(T, Mt, axes=([0], [0]))
    return T


def _form_bound(T, signed: bool) -> float:
    """An upper bound of T[y]^o (signed: of the value; else of |value|) on
    ‖y‖ = 1, for a tensor T of order o: the spectral norm of T as an
    n^h × n^(o−h) matrix, or for even o and signed, λ_max of the
    symmetrised square matrix."""
    o, n = T.ndim, T.shape[0]
    if o == 0:
        return float(T) if signed else abs(float(T))
    h = o // 2
    if o % 2 == 0 and signed:
        if o <= 6:  # the form is unchanged; its matrix's λ_max only drops
            perms = list(itertools.permutations(range(o)))
            T = sum(np.transpose(T, p) for p in perms) / len(perms)
        M = T.reshape(n**h, n**h)
        return float(np.linalg.eigvalsh(0.5 * (M + M.T)).max())
    return float(np.linalg.norm(T.reshape(n**h, n ** (o - h)), 2))


def _kron_power(C, k):
    out = np.ones((1, 1))
    for _ in range(k):
        out = np.kron(out, C)
    return out


class _Bound:
    """B(a) ≥ X'Pφ(X)/X'PX on Ω_a, from a `_Taylor` (module docstring)."""

    def __init__(self, taylor: _Taylor, P, kappa):
        n = taylor.n
        self.t, self.P, self.kappa = taylor, P, kappa
        L = np.linalg.cholesky(P)
        Mt = np.linalg.inv(L).T  # X = Mt y, ‖y‖² = X'PX
        comps = taylor.components
        Pk = P[comps] if comps else np.zeros((0, n))  # (PX)_k = P_k·X
        # round-off of A_K: X'P·Dφ(0)X
        M = P @ taylor.linear_residual
        self.linear = max(0.0, _form_bound(_to_y(0.5 * (M + M.T), Mt), True))
        # the polynomial part of g = Σ_k (PX)_k φ_k: one term per degree
        self.poly = {}
        for o, c in taylor.poly.items():
            T = np.tensordot(Pk, c, axes=([0], [0]))  # order o + 1
            self.poly[o] = max(0.0, _form_bound(_to_y(T, Mt), signed=(o + 1) % 2 == 0))
        self.weights = np.sqrt(np.diag(P)[comps]) if comps else np.zeros(0)
        Z = taylor.variables
        d = len(Z)
        self.C = np.linalg.cholesky(np.linalg.inv(P)[np.ix_(Z, Z)]) if d else None
        if 0 < d <= SIGN_PATTERN_LIMIT:
            self.signs = [
                np.array((1.0,) + p)
                for p in itertools.product((1.0, -1.0), repeat=d - 1)
            ]
        else:
            self.signs = None

    def remainder_form(self, D):
        """An upper bound of D[|x_Z|]^o / ‖y‖^o for a tensor D ≥ 0 on Z:
        max over sign patterns S of ‖((SC)^⊗h)' D (SC)^⊗(o−h)‖ (C C' =
        (P⁻¹)_ZZ; the rows of C⁻¹(L⁻ᵀ)_Z are orthonormal, so this is the
        norm of the form in y)."""
        o, d = D.ndim, D.shape[0]
        if not np.all(np.isfinite(D)):
            return math.inf  # the enclosure overflowed: nothing proved here
        h = o // 2
        Dm = D.reshape(d**h, d ** (o - h))
        if self.signs is None:
            A = _kron_power(np.abs(self.C), h)
            B = _kron_power(np.abs(self.C), o - h)
            return float(np.linalg.norm(A.T @ Dm @ B, 2))
        A = _kron_power(self.C, h)
        B = _kron_power(self.C, o - h)
        sh = np.array([_kron_power(s[None, :], h)[0] for s in self.signs])
        sk = np.array([_kron_power(s[None, :], o - h)[0] for s in self.signs])
        # (SC)^⊗k = S^⊗k C^⊗k, S^⊗k the diagonal of signs s^⊗k
        with np.errstate(over="ignore"):  # a bound too large: inf, checked below
            M = np.matmul(np.matmul(A.T, sh[:, :, None] * Dm[None] * sk[:, None, :]), B)
            # ‖M‖² = λ_max(MM'), on the smaller side
            G = np.matmul(M, np.swapaxes(M, 1, 2))
        if not np.all(np.isfinite(G)):
            return math.inf  # beyond floating point: nothing proved at this level
        top = np.linalg.eigvalsh(G)[:, -1].max()
        return float(math.sqrt(max(top, 0.0)) * (1 + 1e-12))

    def at(self, a, budget=BOX_BUDGET):
        order = self.t.order
        D, boxes = self.t.top_enclosure(self.P, a, budget)
        lam = [self.remainder_form(D[c]) for c in range(D.shape[0])]
        rem = float(sum(w * x for w, x in zip(self.weights, lam))) / math.factorial(
            order
        )
        terms = {"linear": self.linear}
        for o, coef in self.poly.items():
            terms[f"degree {o + 1}"] = coef * a ** ((o - 1) / 2)
        terms["remainder"] = rem * a ** ((order - 1) / 2)
        terms["total"] = sum(terms.values())
        terms["kappa"] = float(self.kappa)
        return terms, D, boxes


def certify(
    model, K, P, A_K, kappa, alpha_linear, order=5, budget=BOX_BUDGET, clock=None
):
    """The largest level ≤ alpha_linear at which (D) is proved.

    See the module's docstring and docs/theory.md §3.1 for the method.

    Parameters
    ----------
    model : PredictionModel
        The model (its symbolic f is differentiated).
    K, P, A_K : numpy.ndarray
        The local law u = −KX, the ellipsoid's matrix and A − BK.
    kappa : float
        κ of the decrease condition.
    alpha_linear : float
        The level the linear rows allow (`alpha_linear_closed_form`).
    order : int
        The order of the Taylor remainder.
    budget : int
        Sub-boxes of the interval enclosure per level.
    clock : callable or None
        Seconds, for `solve_time_s`.

    Returns
    -------
    TerminalCertificate
        The level proved and everything needed to check it.
    """
    clock = clock or time.perf_counter
    t0 = clock()
    taylor = _Taylor(model, K, A_K, order)
    bound = _Bound(taylor, P, kappa)
    limit = kappa * (1.0 - MARGIN)
    tested = 0

    def ok(a):
        nonlocal tested
        tested += 1
        terms, D, boxes = bound.at(a, budget)
        return terms["total"] <= limit, (terms, D, boxes)

    top = float(alpha_linear)
    if not math.isfinite(top):
        top = 1e6
    good, data = ok(top)
    if good:
        alpha, binding = top, "input/state bounds"
    else:
        # a certified level first (decades down), then bisection
        lo, data, _, _ = _level_search(top, ok, REL_TOL)
        alpha, binding = lo, "decrease condition"
        if data is None:
            terms, D, boxes = bound.at(top * 1e-12, budget)
            data = (terms, D, boxes)
    terms, D, boxes = data
    return TerminalCertificate(
        method="taylor-interval",
        order=int(order),
        alpha=float(alpha),
        alpha_linear=float(alpha_linear),
        binding=binding,
        bound=terms,
        variables=list(taylor.variables),
        components=list(taylor.components),
        poly=dict(taylor.poly),
        remainder_bound=D,
        boxes=boxes,
        levels_tested=tested,
        solve_time_s=float(clock() - t0),
    )


def bound_at_levels(model, K, P, A_K, kappa, levels, order=5, budget=BOX_BUDGET):
    """B(a) (the certificate's bound of X'Pφ/X'PX on Ω_a) at each level."""
    bound = _Bound(_Taylor(model, K, A_K, order), P, kappa)
    return [bound.at(float(a), budget)[0]["total"] for a in levels]


# -- the falsifier --------------------------------------------------------


def decrease_ratio(f_batch, K, P, A_K, X):
    """X'Pφ(X) / X'PX at the rows of X (f evaluated in floats)."""
    X = np.atleast_2d(np.asarray(X, float))
    F = np.asarray(f_batch(X, -X @ K.T), float)
    phi = F - X @ A_K.T
    return np.einsum("ij,jk,ik->i", X, P, phi) / np.einsum("ij,jk,ik->i", X, P, X)


def worst_on_level(f_batch, K, P, A_K, a, starts, seed):
    """max of X'Pφ/X'PX on X'PX = a: the best of `starts` L-BFGS-B ascents
    from the best of 50·starts random boundary points; (value, X)."""
    import scipy.optimize

    n = P.shape[0]
    Lt = np.linalg.cholesky(P).T
    rng = np.random.default_rng(seed)

    def X_of(w):
        w = np.atleast_2d(w)
        w = w / np.linalg.norm(w, axis=1, keepdims=True)
        return math.sqrt(a) * np.linalg.solve(Lt, w.T).T

    W = rng.normal(size=(50 * starts, n))
    with np.errstate(all="ignore"):
        r = decrease_ratio(f_batch, K, P, A_K, X_of(W))
    bad = ~np.isfinite(r)
    if bad.any():  # f overflows on the level: (D) does not hold there
        return math.inf, X_of(W[np.argmax(bad)])[0]
    best, bestX = -math.inf, None
    for w0 in W[np.argsort(-r)[:starts]]:

        def neg(w):
            with np.errstate(all="ignore"):
                v = decrease_ratio(f_batch, K, P, A_K, X_of(w))[0]
            return -v if math.isfinite(v) else -1e300

        res = scipy.optimize.minimize(
            neg,
            w0,
            method="L-BFGS-B",
            options=dict(maxiter=200),
        )
        if -res.fun > best:
            best, bestX = float(-res.fun), X_of(res.x)[0]
    return best, bestX


@dataclasses.dataclass
class Falsification:
    """What the falsifier found (`falsify`)."""

    alpha: float
    """α_fals: the smallest level where (D) or (L) was found violated
    (alpha_linear when (D) held at every level tried up to it)."""
    violation: np.ndarray | None
    """A state on X'PX = alpha where (D) fails (None if none was found)."""
    levels_tested: int
    """Levels searched."""
    solve_time_s: float
    """Wall time of the falsifier [s]."""


def falsify(
    f_batch, K, P, A_K, kappa, alpha_linear, starts=24, seed=0, rel_tol=REL_TOL
) -> Falsification:
    """α_fals, by a multi-start local search on the boundary of Ω_a.

    The levels alpha_linear·10^(−k) are tried downwards until one holds,
    then bisected (to `rel_tol`) between the last holding and the first
    failing level.

    Parameters
    ----------
    f_batch : callable
        f on stacked rows (X of shape (S, n), U of shape (S, m)), in floats.
    K, P, A_K : numpy.ndarray
        The terminal ingredients, as `certify`.
    kappa : float
        κ of the decrease condition.
    alpha_linear : float
        The highest level tried.
    starts : int
        Local ascents per level.
    seed : int
        The seed of the random starting points.
    rel_tol : float
        The bisection's relative tolerance.

    Returns
    -------
    Falsification
        The smallest level where a violation was found, and the violating
        state.
    """
    t0 = time.perf_counter()
    top = float(alpha_linear) if math.isfinite(alpha_linear) else 1e6
    tested = 0

    def fails(a):
        nonlocal tested
        tested += 1
        v, X = worst_on_level(f_batch, K, P, A_K, a, starts, seed)
        return v > kappa, X

    bad, Xbad = fails(top)
    if not bad:
        return Falsification(
            float(alpha_linear), None, tested, time.perf_counter() - t0
        )
    _, _, hi, X = _level_search(top, lambda a: _negate(fails(a)), rel_tol)
    Xbad = Xbad if X is None else X
    return Falsification(float(hi), Xbad, tested, time.perf_counter() - t0)


# -- the independent re-check ---------------------------------------------


def _at_rows(T, X):
    """T[x, …, x] for every row x of X: (S,)."""
    v = np.einsum("...j,sj->s...", T, X)
    while v.ndim > 1:
        v = np.einsum("s...j,sj->s...", v, X)
    return v


def recheck(
    cert: TerminalCertificate, f, K, P, A_K, kappa, rows, bounds, samples=4000, seed=1
) -> dict:
    """Checks a certificate from the model's f, in floats.

    Shares nothing with `certify` but the certificate's stored numbers. It
    checks (L) at ``cert.alpha`` through P's eigendecomposition; and, at
    `samples` states of Ω_α (half on its boundary, half uniform inside),
    (D) itself, that the stored Taylor polynomial and remainder bound
    enclose the actual φ, that the stated B(α) is above the actual ratio,
    and that B(α) ≤ κ.

    Parameters
    ----------
    cert : TerminalCertificate
        The certificate to check.
    f : callable
        The model's f(X, u), in floats.
    K, P, A_K : numpy.ndarray
        The terminal ingredients.
    kappa : float
        κ of the decrease condition.
    rows, bounds : numpy.ndarray
        The linear rows c'X and their bounds d (`linear_rows`).
    samples : int
        The random states checked.
    seed : int
        Their seed.

    Returns
    -------
    dict
        'ok', and the worst margin of each check (> 0 is a failure).
    """
    n = P.shape[0]
    a = cert.alpha
    w, V = np.linalg.eigh(P)
    half = V @ np.diag(1.0 / np.sqrt(w)) @ V.T  # P^(-1/2)
    lin = max(math.sqrt(a) * np.linalg.norm(half @ c) - d for c, d in zip(rows, bounds))
    rng = np.random.default_rng(seed)
    Wd = rng.normal(size=(samples, n))
    Wd /= np.linalg.norm(Wd, axis=1, keepdims=True)
    inside = rng.uniform(0, 1, samples - samples // 2) ** (1 / n)
    radius = np.concatenate([np.ones(samples // 2), inside])
    X = math.sqrt(a) * (Wd * radius[:, None]) @ half
    X = X[np.linalg.norm(X, axis=1) > 0]
    phi = np.array([np.asarray(f(x, -K @ x), float) for x in X]) - X @ A_K.T
    qx = np.einsum("ij,jk,ik->i", X, P, X)
    ratio = np.einsum("ij,jk,ik->i", X, P, phi) / qx
    decrease = float(np.max(ratio - kappa))
    worst_rem = -math.inf
    Z = list(cert.variables)
    for c, k in enumerate(cert.components):
        poly = sum(_at_rows(T[c], X) for T in cert.poly.values())
        bound_k = _at_rows(cert.remainder_bound[c], np.abs(X[:, Z]))
        bound_k = bound_k / math.factorial(cert.order)
        slack = 1e-9 * (1 + np.abs(phi[:, k]))
        worst_rem = max(
            worst_rem, float(np.max(np.abs(phi[:, k] - poly) - bound_k - slack))
        )
    total = float(cert.bound.get("total", math.inf))
    above = float(np.max(ratio - total))
    result = dict(
        linear=float(lin),
        decrease=decrease,
        remainder=float(worst_rem) if cert.components else 0.0,
        ratio_vs_bound=above,
        bound_vs_kappa=float(total - kappa),
        samples=int(X.shape[0]),
    )
    result["ok"] = bool(
        lin <= 1e-9 * max(bounds)
        and decrease <= 0
        and result["remainder"] <= 0
        and above <= 1e-12
        and total <= kappa
    )
    return result
