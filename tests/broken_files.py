"""The check shared by the tests of the deliberately broken data files
(``tests/data/broken``, see ``tests/data/ATTRIBUTION.md``)."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import pytest

from thelen import FileFormatError

BROKEN = Path(__file__).resolve().parent / "data" / "broken"


def assert_broken(read: Callable, name: str, problem: str) -> str:
    """``read(BROKEN / name)`` raises a FileFormatError whose message names the
    file and contains ``problem``; returns the message."""
    path = BROKEN / name
    with pytest.raises(FileFormatError) as ei:
        read(path)
    msg = str(ei.value)
    assert str(path) in msg and problem in msg
    return msg
