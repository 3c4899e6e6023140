"""The validation layer itself (drake_ofnmpc/validation.py): each check at
the edges of what it allows, and the one-line message it gives — the
contract is ``owner.name = <value, truncated>: <what is allowed>`` — written
out here from that contract and from docs/limits.md, not read from the
code. The schema tests (tests/test_schema.py, tests/test_bad_input.py) see
these checks only through the configs that call them."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from drake_ofnmpc import validation as V

LIMITS = (Path(__file__).resolve().parents[1] / "docs" / "limits.md").read_text()


def refused(call, *args, **kw) -> str:
    """The message of the ValueError `call(*args, **kw)` raises."""
    with pytest.raises(ValueError) as err:
        call(*args, **kw)
    return str(err.value)


# ------------------------------------------------------------------ limits
@pytest.mark.parametrize(
    "value, row",
    [
        (V.MAX_MAGNITUDE == 1e6, "| \\|value\\| ≤ 1e6 |"),
        (V.MAX_NOISE_STD == 10.0, "| ≤ 10 rad |"),
        (V.MAX_HORIZON_NODES == 200, "| horizon N | 1 … 200 |"),
        (V.MAX_RK4_STEPS == 10_000, "| N × rk4_substeps | ≤ 10 000 |"),
        (V.MAX_SAMPLES == 1_000_000, "| duration / δ | ≤ 1e6 samples"),
        (V.MAX_NOISE_SAMPLES == 10_000_000, "| duration / noise_period | ≤ 1e7 |"),
        (V.MAX_SEED == 2**32 - 1, "| seeds | 0 … 2³² − 1 |"),
        (V.MIN_OBSERVER_E == 1e-4, "| observer e | [1e-4, 1] |"),
        (V.MAX_YAML_NODES == 100_000, "≤ 100 000 values with YAML aliases expanded"),
    ],
)
def test_the_limits_are_the_documented_ones(value, row):
    assert row in LIMITS
    assert value


# -------------------------------------------------------------------- show
def test_show_truncates_to_sixty_characters_and_survives_a_hostile_repr():
    exact = "x" * 58  # repr adds two quotes: 60 characters, kept whole
    assert V.show(exact) == repr(exact)
    longer = "x" * 59  # 61 characters: 57 of them and "..."
    assert V.show(longer) == repr(longer)[:57] + "..."
    assert len(V.show(list(range(1000)))) == 60

    class Hostile:
        def __repr__(self):
            raise RuntimeError("no")

    assert V.show(Hostile()) == "<Hostile>"


def test_a_message_names_owner_and_field_or_the_field_alone():
    assert str(V.refuse("Owner", "field", 3, "why")) == "Owner.field = 3: why"
    assert str(V.refuse("", "field", 3, "why")) == "field = 3: why"


# ------------------------------------------------------------------ number
def test_number_at_the_edges_of_closed_and_open_intervals():
    assert V.number("o", "x", 0.0, 0.0, 1.0) == 0.0
    assert V.number("o", "x", 1.0, 0.0, 1.0) == 1.0
    msg = refused(V.number, "o", "x", 0.0, 0.0, 1.0, lo_open=True)
    assert msg == "o.x = 0.0: must be a finite number in (0, 1]"
    msg = refused(V.number, "o", "x", 1.0, 0.0, 1.0, hi_open=True)
    assert msg == "o.x = 1.0: must be a finite number in [0, 1)"
    assert refused(V.number, "o", "x", -1e-300, 0.0, 1.0).startswith("o.x = -1e-300:")
    assert refused(V.number, "o", "x", 1.0000001, 0.0, 1.0).startswith("o.x = ")
    # no bounds given: every finite number, however large
    assert V.number("o", "x", -1e300) == -1e300
    assert V.number("o", "x", 1e300) == 1e300
    assert V.number("o", "x", np.float32(0.5)) == 0.5


@pytest.mark.parametrize("bad", [math.nan, -math.inf, math.inf, True, "1", None, [1]])
def test_number_refuses_what_is_not_a_finite_real(bad):
    msg = refused(V.number, "o", "x", bad, 0.0, 1.0)
    assert msg == f"o.x = {V.show(bad)}: must be a finite number in [0, 1]"


def test_number_with_allow_inf_takes_plus_infinity_only():
    assert V.number("o", "x", math.inf, 0.0, 1.0, allow_inf=True) == math.inf
    msg = refused(V.number, "o", "x", -math.inf, 0.0, 1.0, allow_inf=True)
    assert msg == "o.x = -inf: must be a number in [0, 1]"
    assert refused(V.number, "o", "x", math.nan, 0.0, 1.0, allow_inf=True)
    # +inf is taken whatever the upper bound says
    assert V.number("o", "x", math.inf, 0.0, 1.0, hi_open=True, allow_inf=True)


def test_positive_is_the_interval_up_to_the_magnitude_limit():
    assert V.positive("o", "x", 1e6) == 1e6
    assert V.positive("o", "x", 1e-300) == 1e-300
    assert refused(V.positive, "o", "x", 0.0) == (
        "o.x = 0.0: must be a finite number in (0, 1e+06]"
    )
    assert refused(V.positive, "o", "x", 1.000001e6)
    assert V.positive("o", "x", 5.0, hi=5.0) == 5.0
    assert V.positive("o", "x", math.inf, allow_inf=True) == math.inf


# ----------------------------------------------------------------- integer
def test_integer_bounds_are_inclusive_and_a_bool_is_not_an_integer():
    assert V.integer("o", "n", 0) == 0  # default lower bound 0
    assert refused(V.integer, "o", "n", -1) == "o.n = -1: must be an integer in [0, ∞]"
    assert V.integer("o", "n", 10**12) == 10**12  # no upper bound by default
    assert V.integer("o", "n", 5, 1, 5) == 5
    assert V.integer("o", "n", np.int64(3), 1, 5) == 3
    assert (
        refused(V.integer, "o", "n", 6, 1, 5) == "o.n = 6: must be an integer in [1, 5]"
    )
    for bad in (True, np.bool_(True), 3.0, "3", None):
        assert refused(V.integer, "o", "n", bad, 1, 5).endswith(
            ": must be an integer in [1, 5]"
        )


# ------------------------------------------------------ flag, choice, text
def test_flag_choice_and_text():
    assert V.flag("o", "f", np.bool_(False)) is False
    assert refused(V.flag, "o", "f", 1) == "o.f = 1: must be true or false"
    assert V.choice("o", "c", "b", ("a", "b")) == "b"
    assert (
        refused(V.choice, "o", "c", "z", ("a", "b")) == "o.c = 'z': must be one of a, b"
    )
    assert refused(V.choice, "o", "c", 1, ("a", "b"))
    assert V.text("o", "t", "x" * 200) == "x" * 200  # the default length limit
    assert refused(V.text, "o", "t", "x" * 201).endswith(
        ": must be a non-empty string of ≤ 200 characters"
    )
    assert refused(V.text, "o", "t", "")
    assert refused(V.text, "o", "t", 5)
    assert V.text("o", "t", "abc", max_len=3) == "abc"
    assert refused(V.text, "o", "t", "abcd", max_len=3).endswith("≤ 3 characters")


# ------------------------------------------------------------------ vector
def test_vector_sizes_magnitudes_and_positivity():
    np.testing.assert_array_equal(V.vector("o", "v", 2.5), [2.5])  # a scalar
    np.testing.assert_array_equal(V.vector("o", "v", [[1, 2], [3, 4]]), [1, 2, 3, 4])
    assert refused(V.vector, "o", "v", [1, 2], 3) == (
        "o.v = [1, 2]: must have 3 entries, not 2"
    )
    assert refused(V.vector, "o", "v", [1, math.nan]).endswith("entries must be finite")
    assert refused(V.vector, "o", "v", [1.000001e6]).endswith(
        "entries must be ≤ 1e+06 in magnitude"
    )
    np.testing.assert_array_equal(V.vector("o", "v", [-1e6, 1e6]), [-1e6, 1e6])
    assert V.vector("o", "v", [5.0], max_abs=5.0)[0] == 5.0
    # positive: above min_positive (default 0), strictly
    assert V.vector("o", "v", [1e-300], positive=True)[0] == 1e-300
    assert refused(V.vector, "o", "v", [0.0], positive=True).endswith(
        "entries must be > 0"
    )
    assert refused(
        V.vector, "o", "v", [1e-6], positive=True, min_positive=1e-6
    ).endswith("entries must be > 1e-06")
    assert V.vector("o", "v", [2e-6], positive=True, min_positive=1e-6)[0] == 2e-6
    assert V.vector("o", "v", [-1.0])[0] == -1.0  # not positive: any sign


@pytest.mark.parametrize(
    "bad", ["abc", ["1", 2], [1, [2, 3]], [True, 1.0], None, {"a": 1}, [1, None]]
)
def test_vector_refuses_what_is_not_a_list_of_numbers(bad):
    assert refused(V.vector, "o", "v", bad) == (
        f"o.v = {V.show(bad)}: must be a list of numbers"
    )


# ------------------------------------------------------------------ matrix
def test_matrix_shape_checks():
    np.testing.assert_array_equal(V.matrix("o", "M", 2.0), [[2.0]])  # a scalar
    assert refused(V.matrix, "o", "M", [[1, 2, 3], [4, 5, 6]]).endswith(
        "has shape (2, 3): must be square"
    )
    assert refused(V.matrix, "o", "M", [1, 2, 3, 4]).endswith(
        "has shape (4,): must be square"
    )
    assert refused(V.matrix, "o", "M", [[1, 0], [0, 1]], 3).endswith(
        "has shape (2, 2): must be (3, 3)"
    )
    assert refused(V.matrix, "o", "M", [[1, "a"], [0, 1]]).endswith(
        "must be a matrix of numbers (a list of rows)"
    )
    assert refused(V.matrix, "o", "M", [[math.inf]]).endswith("entries must be finite")
    assert refused(V.matrix, "o", "M", [[2e6]]).endswith(
        "entries must be ≤ 1e+06 in magnitude"
    )
    assert V.matrix("o", "M", [[1e6]])[0, 0] == 1e6
    assert V.matrix("o", "M", [[3.0]], max_abs=3.0)[0, 0] == 3.0


def test_matrix_symmetry_tolerance_scales_with_the_largest_entry():
    """|M − M'| ≤ 1e-12·max(1, max |M|), entrywise."""
    ok = np.array([[1.0, 0.5e-12], [0.0, 1.0]])
    V.matrix("o", "M", ok)
    bad = np.array([[1.0, 1.5e-12], [0.0, 1.0]])
    assert refused(V.matrix, "o", "M", bad).endswith("must be symmetric")
    # below 1 the tolerance stays 1e-12 (not 1e-12·max |M|, nor more)
    small = np.array([[0.5, 1.5e-12], [0.0, 0.5]])
    assert refused(V.matrix, "o", "M", small).endswith("must be symmetric")
    big = np.array([[1e3, 0.5e-9], [0.0, 1e3]])  # within 1e-12·1e3
    V.matrix("o", "M", big)
    big[0, 1] = 1.5e-9
    assert refused(V.matrix, "o", "M", big).endswith("must be symmetric")


def test_matrix_definiteness_at_its_tolerance():
    """semi: λ_min ≥ −1e-12·scale; positive: λ_min > 1e-12·scale."""
    V.matrix("o", "M", [[1, 1], [1, 1]], definite="semi")  # singular, PSD
    V.matrix("o", "M", np.diag([1.0, -1e-12]), definite="semi")  # at the edge
    assert refused(V.matrix, "o", "M", np.diag([1.0, -2e-12]), definite="semi") == (
        f"o.M = {V.show(np.diag([1.0, -2e-12]))}: must be positive semidefinite"
    )
    assert refused(V.matrix, "o", "M", [[1, 1], [1, 1]], definite="positive").endswith(
        "must be positive definite"
    )
    assert refused(V.matrix, "o", "M", np.diag([1.0, 1e-12]), definite="positive")
    V.matrix("o", "M", np.diag([1.0, 2e-12]), definite="positive")
    # the scale: at max |M| = 1e3 the edge is 1e-9
    assert refused(V.matrix, "o", "M", np.diag([1e3, 0.5e-9]), definite="positive")
    V.matrix("o", "M", np.diag([1e3, 2e-9]), definite="positive")
    V.matrix("o", "M", np.diag([1e3, -0.5e-9]), definite="semi")
    # no definiteness asked: any symmetric matrix
    V.matrix("o", "M", np.diag([1.0, -5.0]))


# ----------------------------------------------------------------- hurwitz
def test_hurwitz_polynomials():
    np.testing.assert_array_equal(V.hurwitz("o", "a", [3, 3, 1], 3), [3, 3, 1])
    msg = refused(V.hurwitz, "o", "a", [0, 1], 2)  # s² + 1: roots ±j (no "-0")
    assert re.fullmatch(
        r"o\.a = \[0, 1\]: s\^2 \+ \.\.\. must be Hurwitz "
        r"\(a root at 0[+-]1j has Re ≥ 0\)",
        msg,
    )
    msg = refused(V.hurwitz, "o", "a", [1, -2], 2)  # roots 1, −2
    assert "a root at 1+0j has Re ≥ 0" in msg
    assert refused(V.hurwitz, "o", "a", [1, 2, 3], 2).endswith("not 3")


# ------------------------------------------------------------- system_name
def test_default_names_count_up_per_base_and_given_names_are_checked():
    base = "test_validation_base"
    assert [V.system_name("o", None, base) for _ in range(3)] == [
        base,
        f"{base}_1",
        f"{base}_2",
    ]
    assert V.system_name("o", None, base + "_other") == base + "_other"
    assert V.system_name("o", "mine", base) == "mine"
    assert V.system_name("o", None, base) == f"{base}_3"  # a given name takes none
    assert refused(V.system_name, "o", "", base).startswith("o.name = '':")


# ------------------------------------------------------------- count_nodes
def test_count_nodes_counts_every_value_and_aliases_at_each_use():
    assert V.count_nodes(5) == 1
    assert V.count_nodes({"a": [1, 2]}) == 5  # the dict, its key, the list, 1, 2
    shared = [1, 2, 3]
    assert V.count_nodes([shared, shared]) == 9  # 1 + 2 × (1 + 3)
    assert V.count_nodes([1, 2], limit=3) == 3
    msg = refused(V.count_nodes, [1, 2, 3], limit=3)
    assert msg == "scenario data has more than 3 values (aliases expanded): refused"
    assert V.count_nodes(list(range(V.MAX_YAML_NODES - 1))) == V.MAX_YAML_NODES
    assert refused(V.count_nodes, list(range(V.MAX_YAML_NODES)))


# --------------------------------------------------------------- in_window
def test_in_window_is_half_open_with_a_sample_time_tolerance():
    assert V.in_window(1.0, 1.0, 2.0)
    assert V.in_window(1.0 - 0.5e-9, 1.0, 2.0)  # round-off below the start
    assert not V.in_window(1.0 - 2e-9, 1.0, 2.0)
    assert V.in_window(2.0 - 2e-9, 1.0, 2.0)
    assert not V.in_window(2.0 - 0.5e-9, 1.0, 2.0)  # the end, to round-off
    assert not V.in_window(2.0, 1.0, 2.0)
    assert not V.in_window(1.0, 1.0, 1.0) and not V.in_window(1.0, 2.0, 1.0)


# ------------------------------------------------------- params_or_default
def test_params_or_default():
    class P:
        checked = 0

        def validate(self):
            P.checked += 1

    assert isinstance(V.params_or_default("o", None, P), P) and P.checked == 0
    given = P()
    assert V.params_or_default("o", given, P) is given and P.checked == 1
    assert refused(V.params_or_default, "o", 3, P) == "o: params must be a P, got int"


# ------------------------------------------------------------ input_bounds
def test_input_bounds_symmetric_per_channel_and_around_the_origin():
    lo, hi = V.input_bounds("o", 2.0, 2)
    np.testing.assert_array_equal(lo, [-2.0, -2.0])
    np.testing.assert_array_equal(hi, [2.0, 2.0])
    assert lo.dtype == float and hi.dtype == float
    lo, hi = V.input_bounds("o", 2.0, 2, u_lower=[-1, -3])  # upper from u_max
    np.testing.assert_array_equal(lo, [-1, -3])
    np.testing.assert_array_equal(hi, [2, 2])
    lo, hi = V.input_bounds("o", 2.0, 2, u_upper=[0.5, 4])
    np.testing.assert_array_equal(lo, [-2, -2])
    np.testing.assert_array_equal(hi, [0.5, 4])
    V.input_bounds("o", 1e-6, 1)  # u_max's edges
    V.input_bounds("o", 1e6, 1)
    assert refused(V.input_bounds, "o", 0.5e-6, 1).startswith("o.u_max = 5e-07:")
    assert refused(V.input_bounds, "o", 1.0000001e6, 1)
    V.input_bounds("o", 1.0, 1, u_lower=[-1e-6], u_upper=[1e-6])  # the origin's edges
    tail = "in every channel (the origin, u = 0, must lie strictly inside the input bounds)"
    assert refused(V.input_bounds, "o", 1.0, 2, u_lower=[-1, -0.5e-6]) == (
        f"o.u_lower = [-1, -5e-07]: must be < 0 {tail}"
    )
    assert refused(V.input_bounds, "o", 1.0, 2, u_upper=[0.5e-6, 1]) == (
        f"o.u_upper = [5e-07, 1]: must be > 0 {tail}"
    )
    assert refused(V.input_bounds, "o", 1.0, 2, u_upper=[1, 2, 3]).endswith(
        "must have 2 entries, not 3"
    )


# ------------------------------------------------------------ state_bounds
def test_state_bounds_from_x_max_or_per_side():
    assert V.state_bounds("o", 2) == (None, None)
    lo, hi = V.state_bounds("o", 2, x_max=[1, 2])
    np.testing.assert_array_equal(lo, [-1, -2])
    np.testing.assert_array_equal(hi, [1, 2])
    lo, hi = V.state_bounds("o", 2, x_lower=[-1, -math.inf])  # no x_max: upper ∞
    np.testing.assert_array_equal(lo, [-1, -math.inf])
    np.testing.assert_array_equal(hi, [math.inf, math.inf])
    lo, hi = V.state_bounds("o", 2, x_max=[1, 2], x_upper=[math.inf, 0.5])
    np.testing.assert_array_equal(lo, [-1, -2])
    np.testing.assert_array_equal(hi, [math.inf, 0.5])
    V.state_bounds("o", 1, x_lower=[-1e-6], x_upper=[1e-6])  # the origin's edges
    V.state_bounds("o", 1, x_lower=[-1e6], x_upper=[1e6])  # the magnitude's
    assert refused(V.state_bounds, "o", 2, x_max=[1, 1e-6]).endswith(
        "entries must be > 1e-06"
    )


def test_state_bounds_refusals_name_the_side():
    inside = "in every component (the origin must lie strictly inside the state bounds)"
    assert refused(V.state_bounds, "o", 2, x_lower=[-1, -0.5e-6]) == (
        f"o.x_lower = [-1, -5e-07]: must be < 0 (or -inf: unbounded) {inside}"
    )
    assert refused(V.state_bounds, "o", 2, x_upper=[1, 0.5e-6]) == (
        f"o.x_upper = [1, 5e-07]: must be > 0 (or inf: unbounded) {inside}"
    )
    assert refused(V.state_bounds, "o", 2, x_lower=[-1, math.inf]).startswith(
        "o.x_lower = [-1, inf]: must be < 0"
    )
    assert refused(V.state_bounds, "o", 2, x_upper=[1]) == (
        "o.x_upper = [1]: must have 2 entries, not 1"
    )
    assert refused(V.state_bounds, "o", 2, x_lower=[-1, math.nan]).endswith(
        "entries must not be NaN"
    )
    assert refused(V.state_bounds, "o", 2, x_upper=[1, 2e6]).endswith(
        "entries must be ≤ 1e+06 in magnitude"
    )
    assert refused(V.state_bounds, "o", 2, x_upper=["a", 1]).endswith(
        "must be a list of numbers"
    )


# --------------------------------------------------------------- index_set
def test_index_set():
    assert V.index_set("o", "i", [3, 1.0], 4) == (1, 3)  # sorted, integral floats
    assert V.index_set("o", "i", [], 4) == ()
    allowed = "must be a list of distinct indices in 0 … 3"
    for bad in ([4], [-1], [1, 1], [1.5], [True], ["1"]):
        assert refused(V.index_set, "o", "i", bad, 4) == f"o.i = {bad!r}: {allowed}"
    for bad in ("12", b"12", 3):
        assert refused(V.index_set, "o", "i", bad, 4) == f"o.i = {bad!r}: {allowed}"
    assert V.index_set("o", "i", (0, 3), 4) == (0, 3)
    assert V.index_set("o", "i", range(4), 4) == (0, 1, 2, 3)


# ----------------------------------------------------------------- weights
def test_weights():
    np.testing.assert_array_equal(V.weights("o", "w", 2.0, 3), [2, 2, 2])
    np.testing.assert_array_equal(V.weights("o", "w", [1, 2], 2), [1, 2])
    assert refused(V.weights, "o", "w", [1, 2], 3) == (
        "o.w = [1, 2]: must have 3 entries, not 2"
    )
    assert refused(V.weights, "o", "w", ["a"], 1).endswith("must be a number or a list")
    np.testing.assert_array_equal(V.weights("o", "w", 1e8, 1), [1e8])  # hi's edge
    msg = refused(V.weights, "o", "w", 1.0000001e8, 1)
    assert msg == "o.w = 100000010.0: entries must be > 0 and ≤ 1e+08"
    assert refused(V.weights, "o", "w", 0.0, 1).endswith(
        "entries must be > 0 and ≤ 1e+08"
    )
    np.testing.assert_array_equal(V.weights("o", "w", 0.0, 1, zero_ok=True), [0.0])
    assert refused(V.weights, "o", "w", -1e-300, 1, zero_ok=True).endswith(
        "entries must be ≥ 0 and ≤ 1e+08"
    )
    assert refused(V.weights, "o", "w", [1, math.inf], 2)
    assert refused(V.weights, "o", "w", [1, math.nan], 2, zero_ok=True)
    np.testing.assert_array_equal(V.weights("o", "w", 5.0, 1, hi=5.0), [5.0])


# ------------------------------------------- where the alternatives differ
def test_matrix_refusals_where_a_looser_check_would_pass():
    """Shapes with more rows than columns, three dimensions, a size past
    the integers CPython caches; an asymmetry that a relative tolerance
    would forgive; definiteness asked with a string built at run time."""
    assert refused(V.matrix, "o", "M", [[1, 2], [3, 4], [5, 6]]).endswith(
        "has shape (3, 2): must be square"
    )
    cube = np.ones((2, 2, 2))
    assert refused(V.matrix, "o", "M", cube).endswith(
        "has shape (2, 2, 2): must be square"
    )
    assert refused(V.matrix, "o", "M", np.eye(3), 2).endswith(
        "has shape (3, 3): must be (2, 2)"
    )
    V.matrix("o", "M", np.eye(300), 300)  # 300 × 300: sizes compared by value
    assert refused(V.matrix, "o", "M", [[1, 2], [1, 1]]).endswith("must be symmetric")
    near = np.array([[1e3, 1e3 + 0.5e-9], [1e3, 1e3]])  # within 1e-12·1e3
    V.matrix("o", "M", near)
    small = np.array([[0.5, 0.8e-12], [0.0, 0.5]])  # within 1e-12 (not 0.5e-12)
    V.matrix("o", "M", small)
    semi, positive = "".join(["se", "mi"]), "".join(["posi", "tive"])
    assert refused(V.matrix, "o", "M", np.diag([1.0, -1.0]), definite=semi).endswith(
        "must be positive semidefinite"
    )
    assert refused(V.matrix, "o", "M", np.eye(2) * [1, 0], definite=positive).endswith(
        "must be positive definite"
    )
    # an indefinite matrix asked to be positive definite says so (not "semi")
    assert refused(
        V.matrix, "o", "M", np.diag([1.0, -1.0]), definite="positive"
    ).endswith("must be positive definite")
    empty = V.matrix("o", "M", np.zeros((0, 0)), definite="positive")
    assert empty.shape == (0, 0)  # nothing to be definite about


def test_sizes_past_the_cached_integers_and_entries_beyond_n():
    V.vector("o", "v", [1.0] * 300, 300)
    lo, hi = V.state_bounds("o", 300, x_upper=[1.0] * 300)
    assert hi.size == 300 and np.isneginf(lo).all()
    assert V.weights("o", "w", [1.0] * 300, 300).size == 300
    assert V.index_set("o", "i", range(300), 300) == tuple(range(300))
    assert refused(V.state_bounds, "o", 2, x_upper=[1, 1, 1]).endswith(
        "must have 2 entries, not 3"
    )
    assert refused(V.weights, "o", "w", [1, 2, 3], 2).endswith(
        "must have 2 entries, not 3"
    )
    assert refused(V.index_set, "o", "i", [5], 4).endswith(
        "must be a list of distinct indices in 0 … 3"
    )


def test_weights_sign_rules_on_both_sides():
    np.testing.assert_array_equal(
        V.weights("o", "w", [1.0, 0.0], 2, zero_ok=True), [1, 0]
    )
    assert refused(V.weights, "o", "w", -1.0, 1).endswith(
        "entries must be > 0 and ≤ 1e+08"
    )
    assert refused(V.weights, "o", "w", 1e8 + 0.5, 1)  # just past hi's default


def test_in_window_at_exactly_the_tolerance():
    start, end, eps = 1.0, 2.0, 1e-9
    assert V.in_window(start - eps, start, end)  # the shifted start is in
    assert not V.in_window(end - eps, start, end)  # the shifted end is out


def test_a_sequence_that_fails_to_convert_is_refused_in_one_line():
    class Broken:
        def __len__(self):
            return 2

        def __getitem__(self, i):
            raise RuntimeError("no")

    msg = refused(V.vector, "o", "v", Broken())
    assert msg.endswith(": must be a list of numbers") and msg.startswith("o.v = ")
