"""Broadcasting helpers shared by the public functions: NumPy's rules in
Python, flat contiguous columns (length 1 or n) for the Rust core."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._numeric import real_array
from .params import BaseParams, MuscleParams


def as_params(params: Any) -> BaseParams:
    """Parameters from a MuscleParams / MuscleParams4 / MuscleParams3 / MuscleParams30, or a mapping of fields (opensim2)."""
    if isinstance(params, BaseParams):
        return params
    if isinstance(params, dict):
        return MuscleParams.from_dict(params)
    raise TypeError(
        f"params must be a thelen.MuscleParams, MuscleParams4, MuscleParams3 or MuscleParams30 (or a dict of MuscleParams fields), "
        f"got {type(params).__name__}"
    )


def as_float(name: str, value: Any, expected: str | None = None) -> np.ndarray:
    """A float64 array of an input: ValueError naming it, the value and ``expected`` if it
    is not plainly real (None, complex, masked, strings, integers beyond float64: see thelen._numeric)."""
    if expected is None:
        return real_array(name, value)
    return real_array(name, value, expected)


def broadcast_shape(named: dict[str, np.ndarray], params: BaseParams | None = None) -> tuple[int, ...]:
    shapes = {k: v.shape for k, v in named.items()}
    if params is not None:
        shapes["params"] = params.shape
    try:
        return np.broadcast_shapes(*shapes.values())
    except ValueError:
        desc = ", ".join(f"{k} {s}" for k, s in shapes.items() if s)
        raise ValueError(f"shapes do not broadcast together: {desc}") from None


def column(x: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """x as a flat contiguous column: length 1 if it is one value, else prod(shape)."""
    if x.size == 1:
        return np.ascontiguousarray(x.reshape(1), dtype=np.float64)
    return np.ascontiguousarray(np.broadcast_to(x, shape), dtype=np.float64).reshape(-1)


_COLUMNS: dict[tuple[int, tuple[int, ...]], tuple[BaseParams, list[np.ndarray]]] = {}


def param_columns(params: BaseParams, shape: tuple[int, ...]) -> list[np.ndarray]:
    """The parameter columns for the core, in the formulation's field order (cached: parameters are immutable)."""
    key = (id(params), shape)
    hit = _COLUMNS.get(key)
    if hit is not None and hit[0] is params:
        return hit[1]
    vals = params._values  # validated, read-only arrays
    cols = [column(vals[k], shape) for k in params.FIELDS]
    if len(_COLUMNS) > 256:
        _COLUMNS.clear()
    _COLUMNS[key] = (params, cols)
    return cols


_VECTORS: dict[int, tuple[BaseParams, np.ndarray]] = {}


def param_vector(params: BaseParams) -> np.ndarray:
    """The fields of one muscle (scalar parameters) as one (F,) array in field order (cached)."""
    hit = _VECTORS.get(id(params))
    if hit is not None and hit[0] is params:
        return hit[1]
    vals = params._values
    vec = np.array([float(vals[k]) for k in params.FIELDS])
    if len(_VECTORS) > 256:
        _VECTORS.clear()
    _VECTORS[id(params)] = (params, vec)
    return vec


#: The most worker threads a call may ask for (4 per core; thread pools are
#: built once per count and reused).
from ._core import MAX_THREADS  # noqa: E402


def check_threads(threads: Any) -> int | None:
    """``threads``: None (all cores) or an integer in [1, MAX_THREADS]."""
    if threads is None:
        return None
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)):
        raise TypeError(f"threads must be an integer in [1, {MAX_THREADS}] or None, got {threads!r}")
    if not 1 <= int(threads) <= MAX_THREADS:
        raise ValueError(f"threads must be in [1, {MAX_THREADS}] (4 per core), got {int(threads)}")
    return int(threads)


def _physical_memory() -> int:
    try:
        import os

        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return 64 * 2**30


#: The largest result a single call allocates (bytes): 3/4 of the machine's
#: memory. Beyond it a clear MemoryError is raised before any work, rather
#: than the process being killed.
MAX_RESULT_BYTES = int(0.75 * _physical_memory())


def _address_space_limit() -> float:
    """The process's address-space limit (``ulimit -v``), bytes; inf when none."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        return math.inf if soft == resource.RLIM_INFINITY else float(soft)
    except (ImportError, OSError, ValueError):
        return math.inf


def check_result_size(n_values: int, what: str) -> None:
    """Refuse a result of ``n_values`` float64 values that would exceed
    MAX_RESULT_BYTES or 3/4 of the address-space limit, before any work
    (an allocation that fails anyway later is NumPy's MemoryError)."""
    need = 8 * n_values
    if need < 1 << 26:  # under 64 MiB: no limit a running interpreter lives under is that tight
        return
    limit = min(MAX_RESULT_BYTES, 0.75 * _address_space_limit())
    if need > limit:
        raise MemoryError(
            f"{what}: the result would take {need / 2**30:.1f} GiB (limit {limit / 2**30:.1f} GiB); "
            "ask for fewer states, muscles or output times, or split the work"
        )
