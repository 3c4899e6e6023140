"""Refusals generated from one schema of the validated fields and their
bounds (docs/limits.md): for every bound, a value just outside is refused
with an error naming the field and the value, and the bound itself (or a
value just inside an open one) is accepted; integers refuse fractions and
booleans; every number refuses NaN, a string and a list; vectors of levels
refuse a zero, a negative and a NaN entry at every position.

A check weakened from `positive` to `number`, an open bound made closed,
or a bound off by one is caught here."""

import dataclasses
import math
import re

import pytest

from drake_ofnmpc import ControllerConfig, ManipulatorParams, ObserverConfig
from drake_ofnmpc.systems.config import FaultConfig, UncertaintyConfig

BIG = 1.0e6

# (class, field, kind, lo, lo_open, hi, hi_open, accept_bounds)
# accept_bounds: the bound values are valid on their own (no other field
# constrains them, e.g. δ must be a multiple of Tp/N)
SCHEMA = [
    (ControllerConfig, "Tp", "real", 0.0, True, BIG, False, False),
    (ControllerConfig, "delta", "real", 0.0, True, BIG, False, False),
    (ControllerConfig, "N", "int", 1, False, 200, False, False),
    (ControllerConfig, "rk4_substeps", "int", 1, False, 500, False, True),
    (ControllerConfig, "u_max", "real", 1e-6, False, BIG, False, True),
    (ControllerConfig, "kappa_fraction", "real", 0.0, True, 1.0, True, True),
    (ControllerConfig, "slack_weight", "real", 0.0, True, 1e8, False, True),
    (ControllerConfig, "state_slack_weight", "real", 0.0, True, 1e8, False, True),
    (ControllerConfig, "terminal_slack_weight", "real", 0.0, True, 1e8, False, True),
    (ControllerConfig, "feasibility_tol", "real", 0.0, True, 1.0, False, True),
    (ControllerConfig, "slack_l2_weight", "real", 0.0, False, 1e8, False, True),
    (ControllerConfig, "sqp_max_iterations", "int", 1, False, 1000, False, True),
    (ControllerConfig, "sqp_tolerance", "real", 1e-14, False, 1.0, False, True),
    (ControllerConfig, "time_budget", "real", 0.0, True, 1.0, False, True),  # ≤ 100·δ
    (ControllerConfig, "delay", "real", 0.0, False, 0.01, False, True),
    (ObserverConfig, "e", "real", 1e-4, False, 1.0, False, True),
    (ObserverConfig, "sat_z1", "real", 0.0, True, BIG, False, True),
    (ObserverConfig, "sat_z2", "real", 0.0, True, BIG, False, True),
    (ObserverConfig, "sat_sigma", "real", 0.0, True, BIG, False, True),
    (ObserverConfig, "sat_x1", "level", 0.0, True, math.inf, False, True),
    (ObserverConfig, "sat_x2", "level", 0.0, True, math.inf, False, True),
    (ManipulatorParams, "J_l", "real", 0.0, True, BIG, False, True),
    (ManipulatorParams, "J_r", "real", 0.0, True, BIG, False, True),
    (ManipulatorParams, "Mgl", "real", 0.0, True, BIG, False, True),
    (ManipulatorParams, "k", "real", 0.0, True, BIG, False, True),
    (UncertaintyConfig, "noise_std", "real", 0.0, False, 10.0, False, True),
    (UncertaintyConfig, "noise_period", "real", 1e-6, False, BIG, False, True),
    (UncertaintyConfig, "noise_bandwidth", "real", 0.0, False, BIG, False, True),
    (UncertaintyConfig, "noise_seed", "int", 0, False, 2**32 - 1, False, True),
    (UncertaintyConfig, "disturbance_offset", "real", -BIG, False, BIG, False, True),
    (UncertaintyConfig, "disturbance_amplitude", "real", -BIG, False, BIG, False, True),
    (UncertaintyConfig, "disturbance_frequency", "real", -BIG, False, BIG, False, True),
    (UncertaintyConfig, "disturbance_start", "real", -BIG, False, BIG, False, True),
    (FaultConfig, "solver_failure_start", "real", -1e9, False, 1e9, False, True),
    (FaultConfig, "measurement_nan_end", "real", -1e9, False, 1e9, False, True),
    (FaultConfig, "dropout_start", "real", -1e9, False, 1e9, False, True),
]


OPTIONAL = {"state_slack_weight", "terminal_slack_weight", "time_budget"}
"""Fields where null means "as another field" (slack_weight) or "the
mode's default" (time_budget)."""


def _validate(cls, field, value):
    """Builds the config with `field = value` and validates it as the
    package does (the manipulator's sizes)."""
    if cls is ManipulatorParams:
        return ManipulatorParams(**{field: value})
    cfg = cls()
    if cls is FaultConfig and field.endswith("_start"):
        # a window needs its end after its start
        end = field.replace("_start", "_end")
        setattr(cfg, end, 1e9)
    setattr(cfg, field, value)
    if cls is ControllerConfig and field == "terminal_box":
        cfg.terminal_set = "box"  # the box is checked where it is used
    if cls is ControllerConfig:
        cfg.validate(n=4, m=1)
    elif cls is ObserverConfig:
        cfg.validate(r=2, m=1)
    else:
        cfg.validate()
    return cfg


def _outside(kind, lo, lo_open, hi, hi_open):
    """Values just beyond each finite bound (the bound itself if open)."""
    out = []
    if math.isfinite(lo):
        out.append(lo if lo_open else (lo - 1 if kind == "int" else _below(lo)))
    if math.isfinite(hi):
        out.append(hi if hi_open else (hi + 1 if kind == "int" else _above(hi)))
    return out


def _below(v):
    return v - max(abs(v) * 1e-9, 1e-12)


def _above(v):
    return v + max(abs(v) * 1e-9, 1e-12)


def _inside(kind, lo, lo_open, hi, hi_open):
    vals = []
    for b, is_open, toward in ((lo, lo_open, _above), (hi, hi_open, _below)):
        if math.isinf(b):
            if b > 0 and kind == "level":
                vals.append(math.inf)  # inf: no saturation
            continue
        vals.append(b if not is_open else (toward(b) if kind != "int" else None))
    return [v for v in vals if v is not None]


CASES = [
    pytest.param(c, f, k, lo, lo_o, hi, hi_o, acc, id=f"{c.__name__}.{f}")
    for c, f, k, lo, lo_o, hi, hi_o, acc in SCHEMA
]


@pytest.mark.parametrize("cls, field, kind, lo, lo_open, hi, hi_open, accept", CASES)
def test_each_bound_refuses_just_outside_and_accepts_itself(
    cls, field, kind, lo, lo_open, hi, hi_open, accept
):
    for bad in _outside(kind, lo, lo_open, hi, hi_open):
        with pytest.raises(ValueError) as err:
            _validate(cls, field, bad)
        msg = str(err.value)  # the field itself, or a rule it is part of
        assert f"{cls.__name__}." in msg and field in msg.split("=")[0], msg
        assert re.search(r"must|entries|between", msg), msg
    if accept:
        for good in _inside(kind, lo, lo_open, hi, hi_open):
            got = _validate(cls, field, good)
            assert getattr(got, field) == good


@pytest.mark.parametrize("cls, field, kind, lo, lo_open, hi, hi_open, accept", CASES)
def test_each_number_refuses_what_is_not_one(
    cls, field, kind, lo, lo_open, hi, hi_open, accept
):
    bad = [math.nan, "1", [1.0], -math.inf]
    if field not in OPTIONAL:
        bad.append(None)
    if kind == "int":
        bad += [True, 2.5, float(max(lo, 1))]
    else:
        bad += [True]
    if kind != "level":
        bad.append(math.inf)
    for b in bad:
        with pytest.raises(ValueError, match=re.escape(f"{cls.__name__}.{field} =")):
            _validate(cls, field, b)


@pytest.mark.parametrize(
    "field, n",
    [("sat_x", 2), ("saturation", 5), ("x_max", 4), ("terminal_box", 4)],
)
def test_every_entry_of_a_vector_of_levels_is_checked(field, n):
    """A zero, a negative or a NaN at any one position is refused."""
    cls = ObserverConfig if field in ("sat_x", "saturation") else ControllerConfig
    base = [7.0] * n
    for i in range(n):
        for bad in (0.0, -1.0, math.nan):
            value = list(base)
            value[i] = bad
            with pytest.raises(
                ValueError, match=re.escape(f"{cls.__name__}.{field} =")
            ):
                _validate(cls, field, value)
    assert getattr(_validate(cls, field, base), field) == base


def test_the_schema_covers_every_numeric_field():
    """Every float or int field of the configs is in SCHEMA or named here
    as validated elsewhere (vectors, matrices, cross-field rules)."""
    elsewhere = {
        "Q",
        "R",
        "x_max",
        "terminal_box",
        "alpha",
        "beta",
        "initial_estimate",
        "sat_x",
        "saturation",
        "solver_options",
        "terminal_alpha",  # a name or a level: tests/test_certificate.py
    }
    listed = {(c, f) for c, f, *_ in SCHEMA}
    missing = []
    for cls in (ControllerConfig, ObserverConfig, ManipulatorParams, UncertaintyConfig):
        for f in dataclasses.fields(cls):
            t = str(f.type)
            numeric = any(w in t for w in ("float", "int")) and "list" not in t
            if numeric and (cls, f.name) not in listed and f.name not in elsewhere:
                missing.append(f"{cls.__name__}.{f.name}")
    assert missing == []


@pytest.mark.parametrize(
    "field, bad",
    [
        ("u_lower", [0.5]),
        ("u_lower", [-1e-7]),
        ("u_lower", [0.0]),
        ("u_lower", [-1.0, -1.0]),
        ("u_lower", [math.nan]),
        ("u_lower", [-2e6]),
        ("u_upper", [-1.0]),
        ("u_upper", [1e-7]),
        ("u_upper", [math.inf]),
        ("u_upper", "abc"),
    ],
)
def test_per_channel_input_bounds_hold_the_origin(field, bad):
    """Each channel's bounds must be finite and hold u = 0 strictly inside
    (lower ≤ −1e-6, upper ≥ 1e-6), one per input."""
    with pytest.raises(ValueError, match=re.escape(f"ControllerConfig.{field} = ")):
        _validate(ControllerConfig, field, bad)
    ok = {"u_lower": [-1e-6], "u_upper": [1e-6]}[field]
    assert getattr(_validate(ControllerConfig, field, ok), field) == ok


def test_per_channel_input_bounds_on_the_command_line(tmp_path, capsys):
    from drake_ofnmpc.cli import main

    rc = main(["run", "--set", "controller.u_upper=[-3]", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        rc == 2
        and len(err) == 1
        and "ControllerConfig.u_upper = [-3.0]: must be > 0" in err[0]
    )
    assert not (tmp_path / "o").exists()
