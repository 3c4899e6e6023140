"""A model of the class, written once: the library derives the rest.

A user writes the dynamics X' = f(X, u) once, generic over the scalar type
(float, AutoDiffXd, symbolic Expression — numpy and `pydrake.math`
functions dispatch on all three), and optionally the output map y = h(X):

    def cart_pole(X, u):
        x, th, xd, thd = X
        ...
        return np.array([xd, thd, xdd, thdd])

    model = SystemModel(cart_pole, n=4, m=1, name="cart_pole")

`SystemModel` traces f once with Drake symbolic variables, differentiates
it symbolically (`pydrake.symbolic.Jacobian`) and generates vectorised
numpy code for f and [∂f/∂X ∂f/∂u] on stacked rows (`symbolic_codegen`):
the fast path of the SQP/RTI solvers, with no hand-written derivatives.
`prediction_model()` gives the controller's model, `plant()` the plant as
a Drake `SymbolicVectorSystem`. It checks, with errors that name the
problem: the dynamics evaluate on symbolic scalars (not `math.*`), have n
entries, vanish at the origin (f(0, 0) = 0: the controller regulates to
the origin), and have finite derivatives.
"""

import dataclasses
import typing

import numpy as np
from pydrake.symbolic import Expression, Jacobian, Variable
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, SymbolicVectorSystem

from .. import validation as V
from .codegen import UnsupportedExpression, batch_function


@dataclasses.dataclass
class NormalForm:
    """A system of the class of section 4.2 with m output channels, each of
    relative degree r, and an internal state of dimension 2 per channel
    (docs/theory.md §4). Vectors are in block order: z = (z1, z2) with
    z1, z2 ∈ R^m, x = (x_1, …, x_r) with x_i ∈ R^m, u ∈ R^m, y = x_1."""

    r: int
    """Relative degree of every channel (x_i ∈ R^m, i = 1 … r)."""
    phi: typing.Callable
    """φ(z, x) -> R^m (a float for m = 1): z2' = φ(z, x)."""
    a: typing.Callable
    """a(x, u) -> R^m, u ∈ R^m: x_r' = C_σ z1 + a(x, u)."""
    c_sigma: typing.Any
    """C_σ: σ = C_σ z1 (an invertible m×m matrix; a non-zero float for m = 1)."""
    phi_gradient: typing.Callable | None = None
    """(z, x) -> ∂φ/∂(z, x), shape (m, (2 + r)·m); None: central differences."""
    a_gradient: typing.Callable | None = None
    """(x, u) -> ∂a/∂(x, u), shape (m, (r + 1)·m); None: central differences."""
    m: int = 1
    """Number of output channels (= inputs)."""

    @property
    def C(self) -> np.ndarray:
        """C_σ as an m×m array."""
        return np.asarray(self.c_sigma, float).reshape(self.m, self.m)

    def grad_phi(self, z, x) -> np.ndarray:
        """∂φ/∂(z, x) at a point.

        Parameters
        ----------
        z : array_like
            The internal state, shape (2m,).
        x : array_like
            The output's chain, shape (r·m,).

        Returns
        -------
        numpy.ndarray
            Shape (m, (2 + r)·m).
        """
        if self.phi_gradient is not None:
            return np.asarray(self.phi_gradient(z, x), float).reshape(self.m, -1)
        v = np.concatenate([z, x]).astype(float)
        k = 2 * self.m
        return _central_jacobian(lambda w: self.phi(w[:k], w[k:]), v, self.m)

    def grad_a(self, x, u) -> np.ndarray:
        """∂a/∂(x, u) at a point.

        Parameters
        ----------
        x : array_like
            The output's chain, shape (r·m,).
        u : array_like
            The input, shape (m,).

        Returns
        -------
        numpy.ndarray
            Shape (m, (r + 1)·m).
        """
        if self.a_gradient is not None:
            return np.asarray(self.a_gradient(x, u), float).reshape(self.m, -1)
        v = np.concatenate([x, np.atleast_1d(u)]).astype(float)
        k = self.r * self.m
        return _central_jacobian(lambda w: self.a(w[:k], w[k:]), v, self.m)


def _central_jacobian(fun, v, rows: int, eps=1e-6) -> np.ndarray:
    J = np.empty((rows, v.size))
    for j in range(v.size):
        d = np.zeros(v.size)
        d[j] = eps
        J[:, j] = (
            np.atleast_1d(fun(v + d)).astype(float)
            - np.atleast_1d(fun(v - d)).astype(float)
        ) / (2 * eps)
    return J


_SCALAR_HINT = (
    "write it with numpy or pydrake.math functions (np.sin, np.cos, ...), "
    "not math.* (they accept floats only, and the model is also evaluated "
    "on AutoDiffXd and symbolic scalars)"
)


_BRANCH_HINT = (
    "a Python `if`, `and`/`or`, `max`/`min` or a comparison on the state "
    "or input needs a number, and f is traced once on symbolic scalars to "
    "generate its code and derivatives: write f without branches, with "
    "smooth functions (e.g. a branch between a and b as a blend "
    "a + (b − a)·(1 + np.tanh(k·s))/2)"
)


def _user_line(err) -> str:
    """' (file.py, line N)' of the innermost frame of `err`'s traceback
    outside pydrake, numpy and this package: the line of the user's function
    that raised (empty if none)."""
    import traceback

    pkg = __file__.rsplit("/models/", 1)[0]
    where = ""
    for fr in traceback.extract_tb(err.__traceback__):
        name = fr.filename
        if "pydrake" in name or "/numpy/" in name or name.startswith(pkg):
            continue
        where = f" ({name.rsplit('/', 1)[-1]}, line {fr.lineno})"
    return where


def _names(owner, what, names, k, default):
    if names is None:
        return [f"{default}{i}" for i in range(k)]
    names = list(names)
    if len(names) != k or not all(isinstance(s, str) and s for s in names):
        raise ValueError(
            f"{owner}.{what} = {V.show(names)}: must be {k} non-empty strings"
        )
    return names


@dataclasses.dataclass
class PredictionModel:
    """X' = f(X, u), with f generic over float / AutoDiffXd / Expression."""

    n: int
    """Number of states."""
    m: int
    """Number of inputs."""
    dynamics: typing.Callable
    """f(X, u) -> array(n); X array(n), u array(m)."""
    jacobians: typing.Callable | None = None
    """(X, u) -> (∂f/∂X (n×n), ∂f/∂u (n×m)) at floats; None: use AutoDiff."""
    dynamics_batch: typing.Callable | None = None
    """Optional vectorised f on stacked rows XU = [X U] (S, n + m) -> (S, n)
    (floats)."""
    jacobians_batch: typing.Callable | None = None
    """Optional vectorised Jacobians: XU (S, n + m) -> [∂f/∂X ∂f/∂u]
    (S, n, n + m) (floats)."""
    symbolic: tuple | None = None
    """Optional (f as Drake Expressions, X Variables, u Variables): what the
    terminal-level certificate differentiates (None: traced from dynamics)."""

    def symbolic_dynamics(self):
        """f as Drake symbolic expressions.

        `symbolic` when given, else f traced once on Drake symbolic scalars.

        Returns
        -------
        f : numpy.ndarray of pydrake.symbolic.Expression
            f(X, u), shape (n,).
        X, u : numpy.ndarray of pydrake.symbolic.Variable
            The variables it is written in.

        Raises
        ------
        ValueError
            Its first line naming the cause, when f cannot be evaluated on
            symbolic scalars.
        """
        if self.symbolic is not None:
            return self.symbolic
        X = [Variable(f"x{i}") for i in range(self.n)]
        U = [Variable(f"u{i}") for i in range(self.m)]
        try:
            with np.errstate(all="ignore"):
                f = self.f(
                    np.array([Expression(v) for v in X]),
                    np.array([Expression(v) for v in U]),
                )
            f = np.array(
                [
                    e if isinstance(e, Expression) else Expression(e)
                    for e in np.asarray(f, dtype=object).reshape(-1)
                ],
                dtype=object,
            )
        except Exception as err:
            msg = str(err).splitlines()[0][:100] if str(err) else type(err).__name__
            raise ValueError(msg) from None
        return f, X, U

    @classmethod
    def for_manipulator(cls, params) -> "PredictionModel":
        """The manipulator's model.

        Parameters
        ----------
        params : ManipulatorParams
            Its parameters; a snapshot is taken, so later changes to the object do
            not affect the model.

        Returns
        -------
        PredictionModel
            The model.
        """
        from .flexible_joint import flexible_joint_model

        return flexible_joint_model(params).prediction_model()

    def f(self, X, u):
        """f(X, u) at one point, of any scalar type.

        Parameters
        ----------
        X : array_like
            The state, shape (n,).
        u : array_like
            The input, shape (m,).

        Returns
        -------
        numpy.ndarray
            X', shape (n,), of the arguments' scalar type.
        """
        return self.dynamics(X, u)

    def f_batch(self, X, U):
        """f at each row of stacked points.

        Parameters
        ----------
        X : numpy.ndarray
            States, shape (S, n).
        U : numpy.ndarray
            Inputs, shape (S, m).

        Returns
        -------
        numpy.ndarray
            Shape (S, n).
        """
        return self.f_batch_xu(np.hstack([X, U]))

    def f_batch_xu(self, XU):
        """f at each row of stacked [X U].

        Parameters
        ----------
        XU : numpy.ndarray
            Shape (S, n + m).

        Returns
        -------
        numpy.ndarray
            Shape (S, n).
        """
        if self.dynamics_batch is not None:
            return self.dynamics_batch(XU)
        n = self.n
        return np.array([np.asarray(self.f(r[:n], r[n:]), float) for r in XU])

    def jac_batch_xu(self, XU):
        """[∂f/∂X ∂f/∂u] at each row of stacked [X U].

        Parameters
        ----------
        XU : numpy.ndarray
            Shape (S, n + m).

        Returns
        -------
        numpy.ndarray
            Shape (S, n, n + m).
        """
        if self.jacobians_batch is not None:
            return self.jacobians_batch(XU)
        n = self.n
        return np.array([np.hstack(self.jac(r[:n], r[n:])) for r in XU])

    def jac(self, X, u):
        """The Jacobians of f at one float point.

        Parameters
        ----------
        X : array_like
            The state, shape (n,).
        u : array_like
            The input, shape (m,).

        Returns
        -------
        A : numpy.ndarray
            ∂f/∂X, shape (n, n).
        B : numpy.ndarray
            ∂f/∂u, shape (n, m).
        """
        if self.jacobians is not None:
            return self.jacobians(X, u)
        from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

        xu = InitializeAutoDiff(np.concatenate([X, u]))
        fx = self.dynamics(xu[: self.n, 0], xu[self.n :, 0])
        G = ExtractGradient(np.asarray(fx))
        return G[:, : self.n], G[:, self.n :]


def _system_evaluator(system, sym, ad, input_port, output_port):
    """``evaluate(X, u, what)``: the time derivatives ('f') or the output
    ('h') of `system` at (X, u), in the scalar type of X and u (float,
    AutoDiffXd or symbolic: the system's own version for each, with one
    Context each)."""
    from pydrake.autodiffutils import AutoDiffXd
    from pydrake.symbolic import Expression as Expr

    versions = {float: system, AutoDiffXd: ad, Expr: sym}
    contexts = {k: s.CreateDefaultContext() for k, s in versions.items()}

    def kind(v):
        return type(np.asarray(v, dtype=object).reshape(-1)[0])

    def evaluate(X, u, what):
        k = kind(
            np.concatenate(
                [
                    np.asarray(X, dtype=object).reshape(-1),
                    np.asarray(u, dtype=object).reshape(-1),
                ]
            )
        )
        k = (
            Expr
            if k in (Expr, Variable)
            else (AutoDiffXd if k is AutoDiffXd else float)
        )
        s, ctx = versions[k], contexts[k]
        X = np.asarray(X, dtype=object if k is not float else float).reshape(-1)
        u = np.asarray(u, dtype=object if k is not float else float).reshape(-1)
        if k is Expr:
            X = np.array(
                [v if isinstance(v, Expr) else Expr(v) for v in X], dtype=object
            )
            u = np.array(
                [v if isinstance(v, Expr) else Expr(v) for v in u], dtype=object
            )
        ctx.SetContinuousState(X)
        s.get_input_port(input_port).FixValue(ctx, u)
        if what == "f":
            return s.EvalTimeDerivatives(ctx).CopyToVector()
        return s.get_output_port(output_port).Eval(ctx)

    return evaluate


class SystemModel:
    """X' = f(X, u), y = h(X), written once; everything else derived.

    Parameters
    ----------
    dynamics : callable
        f(X, u) -> n values, written with numpy or pydrake.math functions so
        that it evaluates on floats, AutoDiffXd and symbolic Expressions.
    n, m : int
        The numbers of states and inputs.
    output : callable or None
        h(X) -> p values; None: no output (output feedback needs one).
    p : int or None
        The output's size; None: from h.
    name : str
        The model's name in messages and systems.
    state_names, input_names : sequence of str or None
        Names of the states and inputs (default x0…, u0…), used in symbolic
        expressions and in files.

    Raises
    ------
    ValueError
        A size or name that does not fit, or an f or h that cannot be
        evaluated, with the model named.
    """

    def __init__(
        self,
        dynamics,
        n: int,
        m: int,
        output=None,
        p: int | None = None,
        name: str = "model",
        state_names=None,
        input_names=None,
    ):
        o = f"SystemModel({name!r})" if isinstance(name, str) else "SystemModel"
        V.text(o, "name", name)
        self.name = name
        self.n = V.integer(o, "n", n, 1, 1000)
        self.m = V.integer(o, "m", m, 1, 1000)
        if not callable(dynamics):
            raise ValueError(
                f"{o}.dynamics = {V.show(dynamics)}: must be a function f(X, u)"
            )
        if output is not None and not callable(output):
            raise ValueError(f"{o}.output = {V.show(output)}: must be a function h(X)")
        self.dynamics = dynamics
        self.output = output
        self.state_names = _names(o, "state_names", state_names, self.n, "x")
        self.input_names = _names(o, "input_names", input_names, self.m, "u")
        self._X = [Variable(s) for s in self.state_names]
        self._U = [Variable(s) for s in self.input_names]
        XU = self._X + self._U
        self.f_expr = self._trace(
            o,
            "dynamics",
            lambda: dynamics(self._sym(self._X), self._sym(self._U)),
            self.n,
        )
        used = set()
        for e in self.f_expr:
            used |= {v.get_id() for v in e.GetVariables()}
        unused = [u.get_name() for u in self._U if u.get_id() not in used]
        if unused:
            raise ValueError(
                f"{o}.dynamics: input(s) {', '.join(unused)} do not enter f(X, u) "
                f"(m = {self.m}): every input must act on the system; drop it "
                "from m or make f use it"
            )
        self.jac_expr = Jacobian(self.f_expr, XU)
        try:
            self.f_batch = batch_function(self.f_expr, XU, f"{name}.f")
            self.jac_batch = batch_function(self.jac_expr, XU, f"{name}.jacobian")
        except UnsupportedExpression as err:
            raise ValueError(
                f"{o}: f or its derivative contains what the code generator does "
                f"not translate ({err}): comparisons come from abs, min, max or "
                "if-then-else; write f with smooth functions"
            ) from None
        if output is None:
            self.p = self.n if p is None else p
            self.h_expr = np.array([Expression(v) for v in self._X])
        else:
            pp = None if p is None else V.integer(o, "p", p, 1, 1000)
            self.h_expr = self._trace(
                o, "output", lambda: output(self._sym(self._X)), pp
            )
            self.p = len(self.h_expr)
        self._check(o)

    @staticmethod
    def _sym(variables):
        return np.array([Expression(v) for v in variables], dtype=object)

    def _trace(self, o, what, call, k):
        try:
            with np.errstate(all="ignore"):  # numpy's object loops warn spuriously
                value = call()
        except TypeError as err:
            msg = str(err).splitlines()[0][:160]
            raise ValueError(
                f"{o}.{what}: cannot be evaluated on symbolic scalars ({msg}); "
                + _SCALAR_HINT
            ) from None
        except RuntimeError as err:
            if "__bool__" not in str(err):
                raise
            raise ValueError(
                f"{o}.{what}: branches on a symbolic value{_user_line(err)}; "
                + _BRANCH_HINT
            ) from None
        try:
            arr = np.asarray(value, dtype=object).reshape(-1)
        except Exception:
            raise ValueError(
                f"{o}.{what}: must return a vector, got {V.show(value)}"
            ) from None
        if k is not None and arr.size != k:
            raise ValueError(f"{o}.{what}: returns {arr.size} entries, must return {k}")
        out = []
        for e in arr:
            if isinstance(e, Expression):
                out.append(e)
            elif isinstance(e, Variable) or V.is_number(e):
                out.append(Expression(e))
            else:
                raise ValueError(
                    f"{o}.{what}: an entry is {type(e).__name__}, not a scalar "
                    "expression; " + _SCALAR_HINT
                )
        return np.array(out, dtype=object)

    def _check(self, o):
        with np.errstate(all="ignore"):  # non-finite values are reported below
            self._check_values(o)

    def _check_values(self, o):
        zero = np.zeros(self.n + self.m)
        f0 = self.f_batch(zero)
        if not np.all(np.isfinite(f0)) or np.abs(f0).max() > 1e-9:
            raise ValueError(
                f"{o}: f(0, 0) = {V.show(np.round(f0, 12).tolist())}: the origin must "
                "be an equilibrium (f(0, 0) = 0); shift the coordinates (and the "
                "input) so that the set point is the origin"
            )
        rng = np.random.default_rng(0)
        pts = np.vstack([zero, rng.uniform(-1.0, 1.0, size=(16, self.n + self.m))])
        J = self.jac_batch(pts)
        bad = ~np.isfinite(J).all(axis=(1, 2))
        if bad[0]:
            raise ValueError(f"{o}: the derivatives of f at the origin are not finite")
        if bad.any():
            x = pts[np.argmax(bad)]
            raise ValueError(
                f"{o}: the derivatives of f are not finite at (X, u) = "
                f"{V.show(np.round(x, 3).tolist())}"
            )

    @classmethod
    def from_system(
        cls,
        system,
        name: str | None = None,
        input_port: int = 0,
        output_port: int | None = None,
    ):
        """A model from a scalar-convertible Drake System.

        f and h are read from the system itself (its time derivatives and, if
        `output_port` is given, that port), converted to symbolic once; the
        dynamics the NLP solvers evaluate are the system's AutoDiffXd and float
        versions.

        Parameters
        ----------
        system : pydrake.systems.framework.System
            A system with continuous state X and a vector input port u.
        name : str or None
            The model's name; None: the system's.
        input_port : int
            The index of the input port u.
        output_port : int or None
            The index of the output port y; None: no output.

        Returns
        -------
        SystemModel
            The model.
        """
        o = "SystemModel.from_system"
        try:
            sym = system.ToSymbolic()
            ad = system.ToAutoDiffXd()
        except Exception as err:
            raise ValueError(
                f"{o}: {system.get_name() or type(system).__name__} is not scalar-"
                f"convertible ({str(err).splitlines()[0][:120]}): write f(X, u) instead"
            ) from None
        n = system.num_continuous_states()
        if n < 1 or system.num_discrete_state_groups() or system.num_abstract_states():
            raise ValueError(f"{o}: the system must have continuous state only (n ≥ 1)")
        if not 0 <= input_port < system.num_input_ports():
            raise ValueError(
                f"{o}.input_port = {input_port}: the system has "
                f"{system.num_input_ports()} input ports"
            )
        m = system.get_input_port(input_port).size()
        evaluate = _system_evaluator(system, sym, ad, input_port, output_port)
        output = (
            None if output_port is None else (lambda X: evaluate(X, np.zeros(m), "h"))
        )
        return cls(
            lambda X, u: evaluate(X, u, "f"),
            n,
            m,
            output=output,
            name=name or system.get_name() or type(system).__name__,
        )

    # ------------------------------------------------------------ derived
    def f(self, X, u):
        """f(X, u) at one point, of any scalar type (the user's own function).

        Parameters
        ----------
        X : array_like
            The state, shape (n,).
        u : array_like
            The input, shape (m,).

        Returns
        -------
        numpy.ndarray
            X', shape (n,).
        """
        return self.dynamics(X, u)

    def jacobians(self, X, u):
        """(∂f/∂X, ∂f/∂u) at one float point (generated code).

        Parameters
        ----------
        X : array_like
            The state, shape (n,).
        u : array_like
            The input, shape (m,).

        Returns
        -------
        A : numpy.ndarray
            ∂f/∂X, shape (n, n).
        B : numpy.ndarray
            ∂f/∂u, shape (n, m).
        """
        J = self.jac_batch(np.concatenate([np.asarray(X, float), np.asarray(u, float)]))
        return J[:, : self.n], J[:, self.n :]

    def prediction_model(self):
        """The controller's model.

        Returns
        -------
        PredictionModel
            The user's f for the NLP solvers (AutoDiffXd), the generated batch
            functions for the SQP/RTI fast path. The same object at every call
            (what the terminal ingredients are cached by).
        """
        if self.__dict__.get("_prediction") is None:
            self._prediction = PredictionModel(
                n=self.n,
                m=self.m,
                dynamics=self.dynamics,
                jacobians=self.jacobians,
                dynamics_batch=self.f_batch,
                jacobians_batch=self.jac_batch,
                symbolic=(self.f_expr, list(self._X), list(self._U)),
            )
        return self._prediction

    def normal_form(self, r: int | None = None):
        """The observer's normal form (docs/theory.md §4).

        For a model of the class with m output channels of relative degree r,
        whose states are ordered in blocks of m, X = (z1, z2, x_1, …, x_r), with
        y = x_1: z1' = z2, z2' = φ(z, x) (no u), x_i' = x_{i+1},
        x_r' = C_σ z1 + a(x, u) with C_σ a constant invertible m×m matrix.
        Checked on the generated derivatives at random points.

        Parameters
        ----------
        r : int or None
            The relative degree; None: n/m − 2.

        Returns
        -------
        NormalForm
            φ, a, C_σ and their gradients.

        Raises
        ------
        ValueError
            Naming the condition that fails.
        """
        o = f"SystemModel({self.name!r}).normal_form"
        r = self._relative_degree(o, r)
        C = self._class_coefficient(o, r)
        return self._normal_form_of(r, C)

    def _relative_degree(self, o, r):
        """r checked against n and m (None: n/m − 2), and y = x_1."""
        m, n = self.m, self.n
        if r is None:
            if n % m or n // m < 3:
                raise ValueError(
                    f"{o}: n = {n} states for m = {m} channels: must be (2 + r)·m "
                    "(blocks z1, z2, x_1, …, x_r of m states each)"
                )
            r = n // m - 2
        r = V.integer(o, "r", r, 1, 1000)
        if n != (2 + r) * m:
            raise ValueError(
                f"{o}: n = {n} states, must be (2 + r)·m = {(2 + r) * m} "
                "(z1, z2, x_1, …, x_r, each m wide): the class has an internal "
                "state of dimension 2 per channel"
            )
        if self.output is not None:
            h = self.h_expr
            ok = len(h) == m and all(
                (h[i] - Expression(self._X[2 * m + i])).Expand().EqualTo(0)
                for i in range(m)
            )
            if not ok:
                raise ValueError(
                    f"{o}: the output must be y = x_1 (states {2 * m + 1}…{3 * m})"
                )
        return r

    def _class_coefficient(self, o, r):
        """C_σ, after checking the class's structure on the generated
        derivatives at random points (each failure named)."""
        m, n = self.m, self.n
        rng = np.random.default_rng(1)
        pts = rng.uniform(-1.0, 1.0, size=(32, n + m))
        with np.errstate(all="ignore"):
            F = self.f_batch(pts)
            J = self.jac_batch(pts)
        tol = 1e-9

        def fail(what):
            raise ValueError(f"{o}: not of the class (docs/theory.md §4): {what}")

        def block(i):  # state block i (0: z1, 1: z2, 2: x_1, …)
            return slice(i * m, (i + 1) * m)

        if np.abs(F[:, block(0)] - pts[:, block(1)]).max() > tol:
            fail("z1' must equal z2 (the derivative of state block 1 is block 2)")
        if np.abs(J[:, block(1), n:]).max() > tol:
            fail("z2' = φ(z, x) must not depend on u")
        for i in range(r - 1):
            if np.abs(F[:, block(2 + i)] - pts[:, block(3 + i)]).max() > tol:
                fail(
                    f"x{i + 1}' must equal x{i + 2} (the output's chain of integrators)"
                )
        xr = block(1 + r)
        C = J[:, xr, block(0)]
        if np.abs(C - C[0]).max() > tol * max(1.0, np.abs(C[0]).max()):
            fail(f"x{r}' must be affine in z1 (a constant coefficient C_σ)")
        C = C[0]
        if np.linalg.matrix_rank(C) < m or np.linalg.cond(C) > 1e12:
            fail(
                f"x{r}' = C_σ z1 + a(x, u) needs a non-zero coefficient C_σ "
                "(an invertible matrix for m > 1), got "
                f"{V.show(np.round(C, 9).tolist())}"
            )
        if np.abs(J[:, xr, block(1)]).max() > tol:
            fail(f"x{r}' must not depend on z2")
        return C

    def _normal_form_of(self, r, C):
        """The `NormalForm` (φ, a and their gradients) of a model of the class."""
        m, n = self.m, self.n
        f = self.dynamics
        rows_phi = np.arange(m, 2 * m)
        rows_a = np.arange((1 + r) * m, (2 + r) * m)

        def scalar(v):
            v = np.asarray(v).reshape(-1)
            return v[0] if m == 1 else v

        def phi(z, x):
            z = np.asarray(z).reshape(-1)
            X = np.array([*z, *np.asarray(x).reshape(-1)], dtype=object)
            with np.errstate(all="ignore"):  # numpy's object loops warn spuriously
                return scalar(
                    np.asarray(f(X, np.array([0.0 * z[0]] * m, dtype=object)))[rows_phi]
                )

        def a(x, u):
            x = np.asarray(x).reshape(-1)
            X = np.array([*([0.0 * x[0]] * (2 * m)), *x], dtype=object)
            u = np.asarray(u, dtype=object).reshape(-1)
            with np.errstate(all="ignore"):
                return scalar(np.asarray(f(X, u))[rows_a])

        def phi_gradient(z, x):
            A = np.concatenate(
                [np.asarray(z, float).reshape(-1), np.asarray(x, float).reshape(-1)]
            )
            return self.jac_batch(np.concatenate([A, np.zeros(m)]))[rows_phi, :n]

        def a_gradient(x, u):
            A = np.concatenate(
                [
                    np.zeros(2 * m),
                    np.asarray(x, float).reshape(-1),
                    np.asarray(u, float).reshape(-1),
                ]
            )
            return self.jac_batch(A)[rows_a, 2 * m :]

        return NormalForm(
            r=r,
            phi=phi,
            a=a,
            c_sigma=float(C[0, 0]) if m == 1 else C,
            phi_gradient=phi_gradient,
            a_gradient=a_gradient,
            m=m,
        )

    def plant(self, name: str | None = None):
        """The model as a Drake system.

        A `ModelPlant` (SymbolicVectorSystems evaluated in C++).

        Parameters
        ----------
        name : str or None
            The system's name; None: the model's.

        Returns
        -------
        ModelPlant
            Input port `u` (m); output ports `state` (X, n; port 0) and `y`
            (h(X), p; port 1).
        """
        return ModelPlant(self, V.system_name("SystemModel.plant", name, self.name))


class ModelPlant(Diagram):
    """A SystemModel as a Drake system: `u` → `state` (X), `y` (h(X)).
    Its continuous state is X (SetContinuousState on its context)."""

    def __init__(self, model: SystemModel, name: str):
        Diagram.__init__(self)
        self.model = model
        b = DiagramBuilder()
        # one system with output [X; h(X)], split (a stateless
        # SymbolicVectorSystem cannot sit in a continuous diagram)
        dyn = b.AddSystem(
            SymbolicVectorSystem(
                state=model._X,
                input=model._U,
                dynamics=model.f_expr,
                output=[*(Expression(v) for v in model._X), *model.h_expr],
            )
        )
        dyn.set_name(f"{model.name}_dynamics")
        split = b.AddSystem(Demultiplexer([model.n, model.p]))
        split.set_name(f"{model.name}_outputs")
        b.Connect(dyn.get_output_port(), split.get_input_port())
        self._u = b.ExportInput(dyn.get_input_port(), "u")
        self._x = b.ExportOutput(split.get_output_port(0), "state")
        self._y = b.ExportOutput(split.get_output_port(1), "y")
        b.BuildInto(self)
        self.set_name(name)

    def Clone(self):
        """A new plant of the same model and name (Drake's Clone of a
        Python Diagram returns a plain Diagram, without these accessors)."""
        return ModelPlant(self.model, self.get_name())

    def get_input_port_u(self):
        return self.get_input_port(self._u)

    def get_output_port_state(self):
        return self.get_output_port(self._x)

    def get_output_port_y(self):
        return self.get_output_port(self._y)
