"""What users feel end to end (docs/speed.md): the text writer formats in the core, byte for
byte as before; ``import thelen`` and ``import thelen.cli`` load no heavy optional module."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from thelen.io.sto import format_rows


def _python_text(rows: np.ndarray, sep: str = "\t") -> bytes:
    """The writer before the core formatted: ``"%.17g" % v`` per value, row by row in Python."""
    return "".join(sep.join("%.17g" % v for v in row) + "\n" for row in rows.tolist()).encode()


def test_format_rows_is_python_percent_17g_byte_for_byte():
    rng = np.random.default_rng(19)
    special = [0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
               2.0**-25, 3 * 2.0**-27, 2.0**-1074 * 7, 0.1, 0.5, 1.5, 2.5, 1e-4, 1e-5, 9.9999999999999995e-05,
               1e16, 1e17, 9.999999999999999e16, 123456789012345678.0, 2.0**60, 2.0**127, 2.0**128, 1e22, 1e23,
               1e38, 1e39, 1e-6, 9.99999999999e-7, 0.30000000000000004, 1 / 3]
    parts = [np.array(special), -np.array(special),
             rng.standard_normal(20_000) * 10.0 ** rng.integers(-320, 308, 20_000),  # every exponent
             rng.integers(0, 2**63, 20_000, dtype=np.int64).view(np.float64),  # random bit patterns (NaNs too)
             rng.integers(1, 2**20, 20_000) * 2.0 ** rng.integers(-80, 0, 20_000),  # short binary fractions: ties
             np.arange(0, 3, 1e-3), rng.standard_normal(20_000)]
    x = np.concatenate(parts)
    x = x[: x.size // 7 * 7].reshape(-1, 7)
    assert format_rows(x) == _python_text(x)
    assert format_rows(x, ",") == _python_text(x, ",")
    assert format_rows(np.empty((0, 3))) == b""


def test_import_thelen_and_the_cli_load_no_heavy_module():
    heavy = ["matplotlib", "pandas", "xarray", "scipy", "jax", "dask", "opensim", "pyarrow", "zarr"]
    code = ("import sys, thelen, thelen.cli; "
            f"print(','.join(m for m in {heavy!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ""
