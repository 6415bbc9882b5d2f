"""Odd Storage tables and what write_sto writes: numbers that are not ASCII decimal,
control characters in header text and labels (refused, so that every file written
reads back), a full disk (the message names the file), huge values without
NumPy warnings. Each broken fixture is in tests/data/broken."""

from __future__ import annotations

import errno
import os
import warnings

import numpy as np
import pytest

from thelen import FileFormatError
from thelen.io import StoTable, read_sto, write_sto

from broken_files import assert_broken
from cli_support import full_disk


@pytest.mark.parametrize(
    "name, problem",
    [
        ("underscore_number.sto", "line 9: value '1_000' in column 'b' is not a number (ASCII decimal only"),
        ("nonascii_digits.sto", "line 9: value '١٢' in column 'a' is not a number (ASCII decimal only"),
        ("overflow_value.sto", "line 9: value '1e999' in column 'b' is not a number (beyond the float64 range"),
        ("nonascii_version.sto", "line 2: version='١' is not an integer"),
    ],
)
def test_broken_tables(name, problem):
    assert_broken(read_sto, name, problem)


def test_number_forms_that_are_read(tmp_path):
    path = tmp_path / "ok.sto"
    path.write_text("t\nendheader\ntime\ta\tb\tc\n0\t1e-3\t+.5\tNaN\n1\t-2.5E+02\t5.\t-inf\n")
    table = read_sto(path)
    assert table.data[0, :2].tolist() == [1e-3, 0.5] and np.isnan(table.data[0, 2])
    assert table.data[1].tolist() == [-250.0, 5.0, -np.inf]


def test_a_non_ascii_separator_is_named(tmp_path):
    path = tmp_path / "nbsp.sto"
    path.write_text("t\nendheader\ntime\ta\n0\u00a01\n", encoding="utf-8")
    with pytest.raises(FileFormatError, match=r"line 4: the character '\\xa0' \(U\+00A0\) separates values"):
        read_sto(path)


# -- write_sto: what it writes reads back, or it refuses -------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, problem",
    [
        (dict(description="note\rendheader"), r"description line 1 'note\\rendheader' holds a line break '\\r'"),
        (dict(description="a\x85b"), r"holds a line break '\\x85'"),
        (dict(description="a\u2028b"), r"holds a line break"),
        (dict(description="bell\x07"), r"holds a control character '\\x07'"),
        (dict(description=" indented"), r"leading or trailing whitespace"),
        (dict(description="\nfirst"), r"starts or ends with an empty line"),
        (dict(name="a\x00b"), r"name 'a\\x00b' holds a control character"),
        (dict(name="tab\there"), r"holds a control character '\\t'"),
        (dict(metadata={"k\x1b": "v"}), r"metadata key"),
        (dict(metadata={"k": "v\rendheader"}), r"the value of metadata 'k'"),
        (dict(metadata={"k": "\ud800"}), r"a lone surrogate"),
    ],
)
def test_write_sto_refuses_what_it_cannot_read_back(tmp_path, kwargs, problem):
    with pytest.raises(ValueError, match=problem):
        write_sto(tmp_path / "x.sto", ([0.0, 1.0], {"a": [1.0, 2.0]}), **kwargs)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("label", ["a\rb", "a\x0bb", "a\x1fb", "a\u2029b", " a"])
def test_write_sto_refuses_control_characters_in_labels(tmp_path, label):
    with pytest.raises(ValueError, match="invalid column label"):
        write_sto(tmp_path / "x.sto", ([0.0, 1.0], {label: [1.0, 2.0]}))
    assert os.listdir(tmp_path) == []


def test_write_sto_keeps_printable_unicode_and_inner_tabs(tmp_path):
    table = StoTable.from_columns([0.0, 1.0], {"μ·Fₘ": [1.0, 2.0]}, name="Länge °", description="a\tb\n\nc é")
    back = read_sto(write_sto(tmp_path / "u.sto", table, metadata={"note": "x\ty=z"}))
    assert back.labels == ["μ·Fₘ"] and back.name == "Länge °" and back.description == "a\tb\n\nc é"
    assert back.metadata["note"] == "x\ty=z"


def test_a_full_disk_names_the_file(tmp_path, monkeypatch):
    full_disk(monkeypatch)
    target = tmp_path / "out.sto"
    with pytest.raises(OSError) as ei:
        write_sto(target, ([0.0, 1.0], {"a": [1.0, 2.0]}))
    assert ei.value.errno == errno.ENOSPC and ei.value.filename == str(target)
    assert str(target) in str(ei.value) and "No space left" in str(ei.value)
    assert os.listdir(tmp_path) == []


def test_huge_values_read_without_numpy_warnings(tmp_path):
    path = tmp_path / "big.sto"
    path.write_text("t\nendheader\ntime\ta\n-1e308\t1e308\n1e308\t-1e308\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table = read_sto(path)
        assert table.time.tolist() == [-1e308, 1e308]
        back = read_sto(write_sto(tmp_path / "back.sto", table))
    assert np.array_equal(back.data, table.data)


# -- reliability (docs/reliability.md): the minor file items ---------------------------------------
def test_write_sto_of_a_read_v3_table_keeps_its_opensim_version_and_data_type(tmp_path):
    from pathlib import Path

    src = read_sto(Path(__file__).parent / "data" / "v3_labels.sto")
    out = write_sto(tmp_path / "copy.sto", src)
    back = read_sto(out)
    # was: both dropped (they are layout keys, and the written file is version 1)
    assert back.metadata["OpenSimVersion"] == src.metadata["OpenSimVersion"] == "4.6-2026-06-22-85aaf64"
    assert back.metadata["DataType"] == "double"
    assert np.array_equal(back.data, src.data) and back.labels == src.labels


def test_a_huge_file_without_a_header_is_refused_before_it_is_read(tmp_path):
    from thelen.io import sto

    sparse = tmp_path / "sparse.sto"
    with open(sparse, "wb") as f:  # 1 GiB of NUL bytes, sparse: no disk used, and it is not read
        f.truncate(1 << 30)
    reads = []
    real = sto.open if hasattr(sto, "open") else open

    class Counting:  # counts the bytes read: refused after the first MiB, not the whole GiB (was: 3.4 s)
        def __init__(self, *a):
            self.f = real(*a)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

        def read(self, n=-1):
            b = self.f.read(n)
            reads.append(len(b))
            return b

    sto.open = Counting
    try:
        with pytest.raises(FileFormatError, match="a binary file"):
            read_sto(sparse)
    finally:
        del sto.open
    assert sum(reads) <= sto.MAX_HEADER
    text = tmp_path / "noheader.sto"
    text.write_bytes(b"1\t2\n" * ((sto.MAX_HEADER // 4) + 10))
    with pytest.raises(FileFormatError, match="no 'endheader' line in its first"):
        read_sto(text)


def test_tiny_and_huge_lengths_are_printed_in_scientific_notation():
    from thelen.io.equilibrium import _fixed

    assert _fixed(0.123456789012, 9) == "0.123456789"  # the ordinary ones as before
    assert _fixed(1e-300, 9) == "1.000000000e-300" and _fixed(3e300, 6) == "3.000000e+300"  # was: 300 zeros, 300 digits
    assert _fixed(0.0, 9) == "0.000000000"
