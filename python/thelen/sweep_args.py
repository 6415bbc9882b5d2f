"""The checks of ``thelen.sweep``'s arguments (the parameter sets, the outputs, the chunk size) and the two
errors every part of a sweep raises: a bad argument (an InputError naming it) and a missing extra.

The scenario checks itself (``thelen.scenario``), the summaries are checked in ``thelen.sweep_summaries``.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from .errors import InputError, MissingExtraError
from .params import BaseParams, MuscleParams


def _bad(field: str | None, message: str) -> InputError:
    """A bad argument: an InputError (a ValueError) naming it."""
    return InputError(message, field=field)


def _need(module: str, what: str):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(f"{what} needs {module.split('.')[0]}: pip install 'thelen[sweep]'") from None


def _as_sets(params: Any, base: BaseParams | None) -> BaseParams:
    if isinstance(params, BaseParams):
        if base is not None:
            raise _bad("base", "base: only for a table of parameters (a dict or DataFrame), not with a MuscleParams")
        p = params
    else:
        if base is None:
            base = MuscleParams()
        if not isinstance(base, BaseParams) or base.shape != ():
            raise _bad("base", f"base: expected a MuscleParams, MuscleParams4, MuscleParams3 or MuscleParams30 of one muscle, got {base!r}")
        if hasattr(params, "to_dict") and hasattr(params, "columns"):  # a pandas DataFrame
            params = {str(c): np.asarray(params[c].to_numpy(), dtype=np.float64) for c in params.columns}
        if not isinstance(params, Mapping):
            raise _bad("params", f"params: expected a MuscleParams / MuscleParams4 / MuscleParams3 / MuscleParams30 of N sets, a dict of arrays or a DataFrame, "
                             f"got {type(params).__name__}")
        type(base)._unknown(params)
        p = base.replace(**dict(params))
    if len(p.shape) != 1 or p.shape[0] < 1:
        raise _bad("params", f"params: expected N >= 1 parameter sets (fields of shape (N,)), got shape {p.shape}")
    return p


def _outputs(outputs: Any, formulation: str) -> tuple[str, ...]:
    from .simulation import SIM_OUTPUTS_OF

    if outputs is None:
        return ()
    if isinstance(outputs, str):
        outputs = [outputs]
    outputs = tuple(outputs)
    allowed = SIM_OUTPUTS_OF[formulation]
    unknown = [k for k in outputs if k not in allowed]
    if unknown:
        raise _bad("outputs", f"outputs: {unknown} are not quantities of a {formulation} simulation; they are {', '.join(allowed)}")
    return tuple(dict.fromkeys(outputs))


def _chunk_size(chunk: Any) -> int:
    if not (isinstance(chunk, (int, np.integer)) and not isinstance(chunk, bool) and 1 <= chunk <= 10**9):
        raise _bad("chunk", f"chunk: the number of sets per chunk must be an integer >= 1, got {chunk!r}")
    return int(chunk)
