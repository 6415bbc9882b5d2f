"""Property tests (hypothesis) of the public functions that read and check input:
the curves, the Signal constructors, read_sto/write_sto, read_osim and
read_controls on mutated small files, the argument checks of evaluate and the
command line. Each test states what must hold for *any* input: a result that
satisfies the function's promise, or one of its documented errors, never a
crash, another exception type, a NumPy warning or a silently wrong value.

Budgets: ``@budget(n)`` runs n examples in ``make test`` (about 20 s in all on
2 cores), THELEN_FUZZ_EXAMPLES of them when that is set (see conftest.py).
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import thelen
from thelen import FileFormatError, MuscleParams, Signal, curves
from thelen.cli import main
from thelen.io import StoTable, read_controls, read_osim, read_sto, write_sto

HERE = Path(__file__).resolve().parent
DATA = HERE / "data"

_FUZZ = int(os.environ.get("THELEN_FUZZ_EXAMPLES", "0") or 0)


def budget(n: int):
    """n examples (THELEN_FUZZ_EXAMPLES when set); the other settings come from the loaded profile."""
    return settings(max_examples=_FUZZ or n, deadline=None)


@contextlib.contextmanager
def no_warnings():
    """A context in which any warning (a NumPy RuntimeWarning, a ComplexWarning...) is an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
odd_values = st.one_of(
    any_float,
    st.integers(min_value=-(10**400), max_value=10**400),
    st.complex_numbers(allow_nan=False, max_magnitude=1e3),
    st.none(),
    st.text(max_size=4),
    st.lists(finite, min_size=0, max_size=3),
    st.booleans(),
)


# -- curves -------------------------------------------------------------------------------------------------
CURVES = {
    "active_force_length": (curves.active_force_length, ("norm_fiber_length", "kshape_active")),
    "passive_force_length": (curves.passive_force_length, ("norm_fiber_length", "fmax_muscle_strain", "kshape_passive")),
    "tendon_force_length": (curves.tendon_force_length, ("tendon_strain", "fmax_tendon_strain")),
    "force_velocity": (curves.force_velocity, ("norm_fiber_velocity", "af", "flen")),
    "force_velocity_inverse": (curves.force_velocity_inverse,
                               ("contractile_force", "activation", "active_force_length", "af", "flen", "damping")),
}


def _valid_curve_arg(name: str, v: float) -> bool:
    if not math.isfinite(v):
        return False
    if name in ("activation", "active_force_length"):
        return 0.0 <= v <= 1.0
    if name in ("norm_fiber_length", "tendon_strain", "norm_fiber_velocity", "contractile_force"):
        return True
    try:  # the constants: the rule of the MuscleParams field of the same name (the documented promise)
        MuscleParams(**{name: v})
    except ValueError:
        return False
    return True


VARIABLES = ("norm_fiber_length", "tendon_strain", "norm_fiber_velocity", "contractile_force", "activation",
             "active_force_length")
VARIABLE = st.one_of(any_float, st.floats(-3, 3), st.sampled_from([0.0, 1.0, 5e-324, 1e-300]))
# Constants: every sign and special value, but magnitudes in [1e-3, 1e3]: at extremes that MuscleParams
# accepts (af = 1e-216 with flen = 1e92) the curves overflow; bounding them is the parameters' domain.
CONSTANT = st.one_of(st.floats(-1e3, 1e3).filter(lambda v: v == 0 or abs(v) >= 1e-3),
                     st.sampled_from([0.0, -0.0, math.nan, math.inf, -math.inf, 1.0, 710.0]))


@budget(1000)
@given(which=st.sampled_from(sorted(CURVES)), data=st.data())
def test_curves_either_refuse_by_name_or_are_never_nan(which, data):
    fn, names = CURVES[which]
    args = [data.draw(VARIABLE if n in VARIABLES else CONSTANT, label=n) for n in names]
    with no_warnings():
        try:
            out = fn(*args)
        except ValueError as exc:
            bad = [n for n, v in zip(names, args) if not _valid_curve_arg(n, v)]
            if which == "force_velocity_inverse" and max(args[1], 1e-6) * args[2] < 1e-300:
                bad.append("active_force_length")  # Fa = 0: the extrapolations are 0/0
            assert bad, f"{which}{tuple(args)} refused valid arguments: {exc}"
            assert str(exc).startswith(f"{which}: ") and any(n in str(exc) for n in bad), str(exc)
            return
    assert all(_valid_curve_arg(n, v) for n, v in zip(names, args)), f"{which}{tuple(args)} accepted {out}"
    assert not (which == "force_velocity_inverse" and max(args[1], 1e-6) * args[2] < 1e-300)
    assert not np.isnan(out), f"{which}{tuple(args)} = NaN"


@budget(300)
@given(which=st.sampled_from(sorted(CURVES)), value=odd_values)
def test_curves_take_real_numbers_only(which, value):
    fn, names = CURVES[which]
    with no_warnings():
        try:
            fn(value, *([0.5] if which == "force_velocity_inverse" else []))
        except ValueError as exc:
            assert names[0] in str(exc)
        else:
            assert isinstance(value, (float, int, bool, list)) and not isinstance(value, complex)


# -- Signal constructors ------------------------------------------------------------------------------------
times_st = hnp.arrays(np.float64, st.integers(2, 8), elements=st.floats(-1e6, 1e6) | st.floats(-1e-300, 1e-300),
                      unique=True).map(np.sort)


@budget(1000)
@given(kind=st.sampled_from(["linear", "cubic", "steps"]), t=times_st, data=st.data())
@example(kind="linear", t=np.array([0.0, 5e-324]), data=None)
@example(kind="cubic", t=np.array([0.0, 1e-15, 1e-5, 0.2, 0.4]), data=None)
def test_signals_either_refuse_or_meet_their_knots(kind, t, data):
    if data is None:  # the examples of the issue
        y = np.array([0.0, 1.0] + [0.0, 1.0, 0.0][: t.size - 2])
    else:
        y = data.draw(hnp.arrays(np.float64, t.size, elements=st.floats(-1e300, 1e300) | st.floats(-10, 10)), label="values")
    with no_warnings():
        try:
            s = getattr(Signal, kind)(t, y)
        except ValueError as exc:
            assert str(exc).startswith(f"Signal.{kind}: "), str(exc)
            return
        got = s(t)
        inside = np.linspace(t[0], t[-1], 7)
        between = s(inside)
    scale = max(float(np.abs(y).max()), 1e-300)
    if kind == "steps":
        assert got[0] == y[0] and np.array_equal(got[1:], y[1:])
    else:
        assert np.all(np.abs(got - y) <= 1e-9 * scale), (t, y, got)
    assert np.isfinite(between).all()


@budget(200)
@given(value=odd_values)
def test_signal_values_are_real_numbers_only(value):
    with no_warnings():
        for make in (lambda v: Signal.constant(v), lambda v: Signal.linear([0.0, 1.0], [0.0, v])):
            try:
                make(value)
            except ValueError as exc:
                assert str(exc).startswith("Signal.")
            else:
                assert value is not None and not isinstance(value, (complex, str))


# -- read_sto / write_sto: write then read back -----------------------------------------------------------
header_text = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)) | st.sampled_from("\r\n\t\x0b\x85\u2028 ="),
                      max_size=12)


@budget(600)
@given(
    name=header_text,
    labels=st.lists(header_text, min_size=0, max_size=4),
    description=header_text,
    metadata=st.dictionaries(header_text, header_text, max_size=3),
    in_degrees=st.booleans(),
    rows=st.integers(0, 5),
    data=st.data(),
)
@example(name="t", labels=["a"], description="note\rendheader", metadata={}, in_degrees=False, rows=2, data=None)
def test_write_sto_then_read_sto_gives_back_the_table(name, labels, description, metadata, in_degrees, rows, data):
    if data is None:
        time = np.arange(rows, dtype=float)
        values = np.zeros((rows, len(labels)))
    else:
        time = np.sort(data.draw(hnp.arrays(np.float64, rows, elements=finite, unique=True), label="time"))
        values = data.draw(hnp.arrays(np.float64, (rows, len(labels)), elements=finite), label="data")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "t.sto"
        try:
            table = StoTable(time, values, labels, name=name, in_degrees=in_degrees)
            with no_warnings():
                write_sto(path, table, metadata=metadata, description=description)
        except (ValueError, TypeError) as exc:
            assert str(exc).startswith(("write_sto: ", "StoTable: ")), str(exc)
            assert os.listdir(tmp) == [], "a refused table left a file"
            return
        back = read_sto(path)
    assert back.name == (name or "t") and back.labels == labels and back.in_degrees == in_degrees
    assert back.description == description
    assert {k: v for k, v in back.metadata.items() if k not in ("version", "nRows", "nColumns", "inDegrees")} == metadata
    assert np.array_equal(back.time, time) and np.array_equal(back.data, values)
    assert np.array_equal(np.signbit(back.data), np.signbit(values))


@budget(300)
@given(
    name=st.text(st.characters(min_codepoint=0x21, max_codepoint=0x7E).filter(lambda c: c != "="), min_size=1, max_size=8),
    labels=st.lists(st.text(st.characters(min_codepoint=0x21, max_codepoint=0x2FF, exclude_categories=("Cc", "Zs")),
                            min_size=1, max_size=6)
                    .filter(lambda x: x.lower() != "time"), unique=True, max_size=3),
)
def test_printable_tables_are_always_written(name, labels):
    assume(name != "endheader")
    with tempfile.TemporaryDirectory() as tmp:
        back = read_sto(write_sto(Path(tmp) / "p.sto", StoTable([0.0, 1.0], np.ones((2, len(labels))), labels, name=name)))
    assert back.name == name and back.labels == labels


# -- numbers in files are ASCII decimal ---------------------------------------------------------------------
DECIMAL = re.compile(r"[+-]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|inf|infinity|nan)", re.IGNORECASE)


def _expected_number(text: str) -> float | None:
    """An independent reading: the grammar of thelen.io._numbers, and no overflow to infinity."""
    if not DECIMAL.fullmatch(text):
        return None
    value = float(text)
    if math.isinf(value) and "inf" not in text.lower():
        return None
    return value


number_text = st.one_of(
    st.from_regex(DECIMAL, fullmatch=True),
    st.text(st.sampled_from("0123456789.eE+-_ infaINFnN١٢٣\u0660\uff11\u00b2"), min_size=1, max_size=8),
    st.floats().map(repr),
    st.integers().map(lambda i: f"{i:_}"),
)


@budget(800)
@given(text=number_text)
@example(text="1_000")
@example(text="١٢")
@example(text="1e999")
def test_numbers_in_files_are_ascii_decimal_only(text):
    assume(text.strip() == text and text and not any(c.isspace() for c in text))
    expected = _expected_number(text)
    with tempfile.TemporaryDirectory() as tmp:
        sto = Path(tmp) / "n.sto"
        sto.write_text(f"n\nendheader\ntime\ta\n0\t{text}\n", encoding="utf-8")
        osim = Path(tmp) / "n.osim"
        osim.write_text('<OpenSimDocument Version="40000"><Model><ForceSet><objects><Thelen2003Muscle name="m">'
                        f"<Flen>{text}</Flen></Thelen2003Muscle></objects></ForceSet></Model></OpenSimDocument>",
                        encoding="utf-8")
        try:
            got = read_sto(sto).data[0, 0]
        except FileFormatError as exc:
            assert expected is None, f"{text!r} ({expected}) refused: {exc}"
            assert "line 4" in str(exc) and "column 'a'" in str(exc)
        else:
            assert expected is not None, f"{text!r} read as {got}"
            assert got == expected or (math.isnan(got) and math.isnan(expected))
        try:
            flen = read_osim(osim)["m"].flen
        except FileFormatError as exc:
            # the element named, or (opensim4's rule between fields) the value of flen
            assert "muscle 'm'" in str(exc) and ("<Flen>" in str(exc) or "flen = " in str(exc))
            # a 4.x file: opensim4 (flen > 1, and its threshold theta, 0.95 by default, > 1/flen)
            theta = thelen.DEFAULTS_OPENSIM4["fv_linear_extrap_threshold"]
            assert expected is None or not expected > 1.0 / theta or not math.isfinite(expected)
        else:
            assert flen == expected


# -- read_osim / read_controls / read_sto on mutated small files ---------------------------------------------
SMALL = {
    "osim": [DATA / "mixed_v40600.osim", DATA / "defaults_block_v20302.osim"],
    "controls": [DATA / "controls_linear.xml"],
    "sto": [DATA / "v3_labels.sto", DATA / "v1_crlf_trailing_tabs.mot"],
}
READERS = {"osim": read_osim, "controls": read_controls, "sto": read_sto}


@st.composite
def mutated(draw, kind):
    src = draw(st.sampled_from(SMALL[kind]))
    data = bytearray(src.read_bytes())
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["flip", "delete", "insert", "duplicate", "number", "truncate"]))
        i = draw(st.integers(0, max(len(data) - 1, 0)))
        if op == "flip" and data:
            data[i] = draw(st.integers(0, 255))
        elif op == "delete":
            del data[i : i + draw(st.integers(1, 40))]
        elif op == "insert":
            data[i:i] = draw(st.sampled_from([b"<", b">", b"</x>", b"<x>", b"&amp;", b"&bogus;", b"\x00", b"\t", b"\r\n",
                                              b"endheader\n", b"=", b"nan", b"1_0", "١".encode(), b"<!-- -->",
                                              b"<!DOCTYPE x>", b"1e999", b"-", b"\xff\xfe"]))
        elif op == "duplicate":
            j = draw(st.integers(i, min(len(data), i + 200)))
            data[j:j] = data[i:j]
        elif op == "number":
            m = list(re.finditer(rb"[-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?", bytes(data)))
            if m:
                hit = draw(st.sampled_from(m))
                data[hit.start() : hit.end()] = draw(st.sampled_from([b"-1", b"0", b"1e308", b"-1e-320", b"inf", b"nan",
                                                                      b"", b"x", b"1e999", b"0.0000001"]))
        elif op == "truncate":
            del data[i:]
    return src, bytes(data)


@pytest.mark.parametrize("kind", ["osim", "controls", "sto"])
@budget(400)
@given(data=st.data())
def test_readers_on_mutated_files_give_a_result_or_a_file_format_error(kind, data):
    src, blob = data.draw(mutated(kind))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / src.name
        path.write_bytes(blob)
        with no_warnings():
            try:
                out = READERS[kind](path)
            except FileFormatError as exc:
                msg = str(exc)
                assert str(path) in msg and len(msg) < 1000, msg
                return
    if kind == "osim":
        for name in out.names:
            p = out[name]
            assert all(np.isfinite(v) for v in p.as_dict().values())
    elif kind == "controls":
        for sig in out.values():
            assert np.isfinite(sig.values).all()
    else:
        assert np.isfinite(out.time).all() and (np.diff(out.time) > 0).all()


# -- evaluate's argument checks -----------------------------------------------------------------------------
def _plainly_real(value) -> bool:
    if isinstance(value, bool) or value is None or isinstance(value, (complex, str)):
        return isinstance(value, bool)
    if isinstance(value, int):
        return abs(value) <= 1.7976931348623157e308
    return True  # floats, lists of floats


@budget(500)
@given(which=st.sampled_from(["activation", "fiber_length", "mtu_length", "excitation", "mtu_speed"]), value=odd_values)
def test_evaluate_refuses_with_a_value_error_naming_the_argument(which, value):
    """Whatever the value: a result or a ValueError (never a KeyError, an OverflowError, a
    NumPy warning); a value that is not plainly real is refused naming the argument. (What
    the model does with real values at the edges of its domain is tested with the domain.)"""
    args = dict(activation=0.5, fiber_length=0.1, mtu_length=0.3, excitation=0.5, mtu_speed=0.0)
    args[which] = value
    with no_warnings():
        try:
            thelen.evaluate(MuscleParams(), **args)
        except ValueError as exc:
            if not _plainly_real(value):
                assert str(exc).startswith(f"{which}: "), str(exc)
            return
    assert _plainly_real(value) or (which == "excitation" and value is None), f"{which}={value!r} accepted"


# -- the command line -------------------------------------------------------------------------------------------
ARM = DATA / "legacy_v20302_arm26.osim"
SPECIAL = ["inf", "-inf", "nan", "0", "-1", "1e-12", "1e9", "1e308", "-1e308", "5e-324", "1_0", "１", "x", ""]
# times within a few seconds and output intervals of at least 1 ms when accepted (so that a run that
# passes every check stays small), plus every special value
time_text = st.one_of(st.floats(-2.0, 2.0).map(repr), st.sampled_from(SPECIAL))
dt_text = st.one_of(st.floats(1e-3, 2.0).map(repr), st.sampled_from(SPECIAL))


@budget(100)
@given(t0=st.none() | time_text, t1=st.none() | time_text, dt=st.none() | dt_text,
       threads=st.none() | st.sampled_from(["-1", "0", "1", "2", "x", "99999999999999999999"]))
def test_cli_simulate_options_end_in_a_result_or_one_line(t0, t1, dt, threads):
    extra = [x for k, v in (("--t0", t0), ("--t1", t1), ("--dt", dt), ("--threads", threads)) if v is not None for x in (k, v)]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "o.sto"
        res = CliRunner().invoke(main, ["simulate", str(ARM), "--muscle", "TRIlong", "--excitation", "0.5",
                                        "--mtu-length", "0.3", "-o", str(out), "-q", *extra])
        assert "Warning" not in res.stderr and "Traceback" not in res.output, res.output
        if res.exit_code == 0:
            assert out.exists()
            return
        assert res.exit_code in (1, 2), res.output
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("thelen: error: "), res.stderr
        assert not out.exists()


@pytest.mark.parametrize("name", ["params", "evaluate", "equilibrium", "simulate", "muscles", "curves", "sampling", "files", "cli"])
def test_the_long_fuzz_cases_hold_on_a_few_seeds(name):
    """``make fuzz``'s drivers (tests/fuzz/cases.py, docs/reliability.md), a few fixed seeds each: CI's short
    budget keeps them running, the long run is ``make fuzz``."""
    import sys

    sys.path.insert(0, str(HERE / "fuzz"))
    from cases import CASES

    for seed in range(3):
        CASES[name](np.random.default_rng(seed))
