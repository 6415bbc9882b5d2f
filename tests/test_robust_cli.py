"""The command line on hostile input: every failure one line ``thelen: error: ...``
and exit 1, never a traceback; outputs never overwrite inputs; the result's memory
estimated before any work; a full disk names the file; no NumPy warnings."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from thelen.io import sto as sto_module

from broken_files import BROKEN
from cli_support import full_disk, one_line_error, run

HERE = Path(__file__).resolve().parent
DATA = HERE / "data"
TRIAL = DATA / "leg6dof9musc_os2x"
MODEL = TRIAL / "leg6dof9musc_adjustedMass.osim"
CONTROLS = TRIAL / "leg6dof9musc_added_mass_controls.xml"
LENGTHS = TRIAL / "leg6dof9musc_added_mass_CMC_MuscleTendonLength_opensim46.sto"
STATES = TRIAL / "leg6dof9musc_added_mass_states.sto"
ARM = DATA / "legacy_v20302_arm26.osim"




def _arm(tmp_path, *extra):
    return run("simulate", ARM, "--muscle", "TRIlong", "--excitation", "0.5", "--mtu-length", "0.3",
               "-o", tmp_path / "o.sto", *extra)


# -- item 5: one line, exit 1 ------------------------------------------------------------------------
def test_deeply_nested_model_is_read(tmp_path):
    """1,100 nested elements raised RecursionError (a traceback)."""
    text = MODEL.read_text().replace("</ForceSet>", "<G>" * 1100 + "</G>" * 1100 + "</ForceSet>", 1)
    deep = tmp_path / "deep.osim"
    deep.write_text(text)
    res = run("info", deep)
    assert res.exit_code == 0, res.output
    assert "9 Thelen 2003 muscle(s)" in res.output


def test_unknown_encoding_is_one_line():
    one_line_error(run("info", BROKEN / "unknown_encoding.osim"), "unknown_encoding.osim", "unknown encoding: bogus")


@pytest.mark.parametrize("option, value", [("--t1", "inf"), ("--t0", "-inf"), ("--t1", "nan"), ("--dt", "inf"),
                                           ("--rtol", "nan")])
def test_non_finite_times_and_tolerances(tmp_path, option, value):
    one_line_error(_arm(tmp_path, option, value), option, "must be a finite number", value)
    assert not (tmp_path / "o.sto").exists()


@pytest.mark.parametrize("value", ["-1", "0", "99999999999999999999999"])
def test_threads_must_be_a_positive_integer(tmp_path, value):
    one_line_error(_arm(tmp_path, "--threads", value), "--threads must be a positive integer", value)


def test_the_result_memory_is_estimated_before_any_work(tmp_path):
    line = one_line_error(_arm(tmp_path, "--dt", "1e-12"), "--dt 1e-12 s", "1e+12 output times", "GiB", "limit")
    assert "for 1 muscle" in line
    line = one_line_error(run("simulate", ARM, "--excitation", "0.5", "--mtu-length", "0.3", "--t1", "1e9",
                              "-o", tmp_path / "o.sto"), "default output interval of 0.001 s", "[0, 1e+09] s", "GiB")
    assert "6 muscles" in line
    one_line_error(_arm(tmp_path, "--dt", "1e-320"), "--dt", "GiB")
    one_line_error(_arm(tmp_path, "--t0", "-1e308", "--t1", "1e308"), "t1 - t0 overflows")
    assert not (tmp_path / "o.sto").exists()


@pytest.mark.parametrize("value", ["inf", "nan"])
def test_non_finite_mtu_length_value(tmp_path, value):
    res = run("simulate", ARM, "--muscle", "TRIlong", "--excitation", "0.5", "--mtu-length", value, "-o", tmp_path / "o.sto")
    one_line_error(res, "--mtu-length must be a finite number > 0 m")


def test_a_huge_value_in_a_table_gives_no_numpy_warnings(tmp_path):
    for rows in ("0\t0.3\n0.5\t1e308\n1\t0.3\n", "-1e308\t0.3\n1e308\t0.3\n", "0\t1e308\n1\t1e308\n"):
        path = tmp_path / "big.sto"
        path.write_text("lengths\nendheader\ntime\tTRIlong\n" + rows)
        for cmd in (["simulate", ARM, "--muscle", "TRIlong", "--excitation", "0.5", "--mtu-length", path, "-o", tmp_path / "o.sto"],
                    ["simulate", ARM, "--muscle", "TRIlong", "--excitation", path, "--mtu-length", "0.3", "-o", tmp_path / "o.sto"],
                    ["equilibrium", ARM, "--muscle", "TRIlong", "--activation", "0.5", "--mtu-length", path]):
            res = run(*cmd)
            assert "Warning" not in res.stderr, res.stderr
            if res.exit_code:
                one_line_error(res)


def test_unforeseen_errors_are_one_line_too(tmp_path, monkeypatch):
    import thelen.cli as cli

    def boom(*a, **k):
        raise RuntimeError("something nobody expected")

    monkeypatch.setattr(cli, "_read_model", boom)
    one_line_error(run("info", MODEL), "internal error: RuntimeError: something nobody expected", "THELEN_TRACEBACK=1")


def test_subprocess_with_the_issue_inputs_has_no_traceback(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "THELEN_TRACEBACK"}
    for args in (["simulate", str(ARM), "--excitation", "0.5", "--mtu-length", "0.3", "--t1", "inf", "-o", str(tmp_path / "o.sto")],
                 ["simulate", str(ARM), "--excitation", "0.5", "--mtu-length", "0.3", "--threads", "-1", "-o", str(tmp_path / "o.sto")],
                 ["info", str(BROKEN / "unknown_encoding.osim")]):
        res = subprocess.run([sys.executable, "-m", "thelen", *args], capture_output=True, text=True, timeout=120, env=env)
        assert res.returncode == 1, res.stderr
        assert len(res.stderr.strip().splitlines()) == 1 and res.stderr.startswith("thelen: error: "), res.stderr


# -- item 6: an output is never an input ---------------------------------------------------------------
def _inputs(tmp_path):
    for src in (MODEL, CONTROLS, LENGTHS, STATES):
        shutil.copy(src, tmp_path / src.name)
    return (tmp_path / MODEL.name, tmp_path / CONTROLS.name, tmp_path / LENGTHS.name, tmp_path / STATES.name)


def _unchanged(*paths):
    return {p: p.read_bytes() for p in paths}


def test_simulate_refuses_to_overwrite_its_mtu_table(tmp_path):
    """`thelen simulate m.osim --mtu-length mtu.sto -o mtu.sto` overwrote its input, exit 0."""
    model, controls, lengths, states = _inputs(tmp_path)
    before = _unchanged(lengths)
    res = run("simulate", model, "--excitation", controls, "--mtu-length", lengths, "-o", lengths)
    one_line_error(res, f"-o {lengths} is the same file as the input --mtu-length", "refusing to overwrite")
    assert _unchanged(lengths) == before


@pytest.mark.parametrize("which", ["--excitation", "--initial-state"])
def test_simulate_refuses_every_input_as_output(tmp_path, which):
    model, controls, lengths, states = _inputs(tmp_path)
    table = tmp_path / "table.sto"
    shutil.copy(STATES if which == "--initial-state" else LENGTHS, table)
    args = {"--excitation": controls, "--mtu-length": lengths}
    args[which] = table
    before = _unchanged(table)
    res = run("simulate", model, *[x for kv in args.items() for x in kv], "-o", table)
    one_line_error(res, f"the input {which}")
    assert _unchanged(table) == before


def test_through_symbolic_and_hard_links_and_dotdot(tmp_path):
    model, controls, lengths, states = _inputs(tmp_path)
    before = _unchanged(lengths)
    (tmp_path / "sub").mkdir()
    os.symlink(lengths, tmp_path / "link.sto")
    os.link(lengths, tmp_path / "hard.sto")
    for out, how in ((tmp_path / "link.sto", "symbolic link"), (tmp_path / "hard.sto", "hard link"),
                     (tmp_path / "sub" / ".." / lengths.name, "'..'")):
        res = run("simulate", model, "--excitation", controls, "--mtu-length", lengths, "-o", out)
        one_line_error(res, how, "refusing to overwrite")
    # and an input given through a link, written to the real name
    res = run("simulate", model, "--excitation", controls, "--mtu-length", tmp_path / "link.sto", "-o", lengths)
    one_line_error(res, "refusing to overwrite")
    assert _unchanged(lengths) == before


def test_equilibrium_and_curves_refuse_too(tmp_path):
    model, controls, lengths, states = _inputs(tmp_path)
    before = _unchanged(lengths, model)
    res = run("equilibrium", model, "--activation", "0.5", "--mtu-length", lengths, "-o", lengths)
    one_line_error(res, "the input --mtu-length")
    fig = tmp_path / "fig.png"
    os.symlink(model, fig)
    one_line_error(run("curves", fig, "-o", fig), "the input MODEL")
    assert _unchanged(lengths, model) == before


def test_two_outputs_on_one_file_are_refused(tmp_path):
    os.symlink(tmp_path / "out.sto", tmp_path / "out.png")
    one_line_error(run("demo", "-o", tmp_path / "out.sto", "--plot", tmp_path / "out.png"), "the output --plot")


def test_outputs_that_are_not_inputs_still_work(tmp_path):
    model, controls, lengths, states = _inputs(tmp_path)
    res = run("simulate", model, "--excitation", controls, "--mtu-length", lengths, "-o", tmp_path / "new.sto", "-q")
    assert res.exit_code == 0, res.output


# -- item 7: a full disk names the file --------------------------------------------------------------------
def test_a_full_disk_is_one_line_naming_the_file(tmp_path, monkeypatch):
    full_disk(monkeypatch)
    out = tmp_path / "out.sto"
    res = run("simulate", ARM, "--muscle", "TRIlong", "--excitation", "0.5", "--mtu-length", "0.3", "-o", out, "-q")
    one_line_error(res, str(out), "No space left on device")
    assert os.listdir(tmp_path) == []


def test_odd_file_names_still_give_a_readable_table(tmp_path):
    out = tmp_path / "a=b\tc.sto"
    res = run("simulate", ARM, "--muscle", "TRIlong", "--excitation", "0.5", "--mtu-length", "0.3", "--t1", "0.01",
              "-o", out, "-q")
    assert res.exit_code == 0, res.output
    assert sto_module.read_sto(out).name == "a-b\\tc"
