"""What every benchmark script needs first: ``python/`` and ``tests/`` of this
checkout on ``sys.path`` (thelen itself, ``tests/states.py``,
``tests/opensim_harness.py``), and the OpenSim harness where ``opensim`` is
importable (``H``; ``HAVE_OSIM`` says whether)."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "python"))

try:
    import opensim_harness as H  # noqa: E402

    HAVE_OSIM = H.AVAILABLE
except Exception:  # pragma: no cover
    H = None
    HAVE_OSIM = False
