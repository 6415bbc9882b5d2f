"""Parameter sets for sweeps: random samples of named fields around a base muscle.

Each sampler takes one muscle (``MuscleParams``, ``MuscleParams4``,
``MuscleParams3`` or ``MuscleParams30`` of scalar fields), a ``spread`` mapping field names to how far each varies,
the number of sets ``n`` and ``rng`` (an int, a ``numpy.random.Generator``
or None for fresh entropy), and returns a parameter set of the same class
with fields of shape (n,): the varied fields sampled, every other field the
base's value. The same ``rng`` integer gives the same sets, bit for bit.

* :func:`uniform`: independent uniform draws in each field's interval.
* :func:`latin_hypercube`: a Latin hypercube in the fields' intervals
  (``scipy.stats.qmc.LatinHypercube``, scrambled): each field's interval is
  cut into n equal strata and each stratum holds exactly one set.
* :func:`normal`: independent normal draws around the base value.

A spread is, per field (see :func:`parse_spread`):

* a fraction ``0.1`` or text ``"10%"``, ``"±10%"``, ``"+-10%"``: relative to
  the base value. For ``uniform`` / ``latin_hypercube`` the interval
  ``[base (1 - 0.1), base (1 + 0.1)]``; for ``normal`` a standard deviation
  of ``0.1 |base|``;
* a pair ``(low, high)`` or text ``"0.9:1.1"``: absolute bounds (for
  ``normal``: the mean and the standard deviation, in the field's unit).

Fields are sampled in the class's field order (``FIELDS``), whatever the
order of ``spread``, so that the sets depend only on the spreads and
``rng``. Sets the model forbids (a negative length, ``flen <= 1``,
``fv_linear_extrap_threshold <= 1/flen``...) are refused before any work:
a ``ValueError`` naming the field, the set and the value (an interval whose
ends are invalid is refused before sampling).
"""

from __future__ import annotations

import math
import re
from typing import Any, Mapping

import numpy as np

from ._broadcast import check_result_size
from ._numeric import shown_value
from .params import FIELD_INFO_OPENSIM4, BaseParams
from .errors import InputError, ParameterError

__all__ = ["uniform", "normal", "latin_hypercube", "parse_spread", "SAMPLERS"]

def _bad(field: str | None, message: str) -> InputError:
    """A bad argument: an InputError (a ValueError) naming it."""
    return InputError(message, field=field)


_PERCENT = re.compile(r"^\s*(?:±|\+-|\+/-)?\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*%\s*$")
_RANGE = re.compile(r"^\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*:\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*$")


def parse_spread(name: str, spec: Any) -> tuple[str, float, float]:
    """One field's spread as ``("relative", fraction, 0)`` or ``("absolute", a, b)``.

    >>> parse_spread("optimal_fiber_length", "±10%")
    ('relative', 0.1, 0.0)
    >>> parse_spread("tendon_slack_length", "0.24:0.26")
    ('absolute', 0.24, 0.26)
    >>> parse_spread("flen", "ten")
    Traceback (most recent call last):
    ...
    thelen.errors.InputError: spread of flen: expected a fraction (0.1), a percentage ('±10%', '+-10%', '10%') or bounds ('low:high', (low, high)), got 'ten'
    """
    expected = "a fraction (0.1), a percentage ('±10%', '+-10%', '10%') or bounds ('low:high', (low, high))"
    kind: str
    if isinstance(spec, str):
        m = _PERCENT.match(spec)
        r = _RANGE.match(spec)
        if m:
            kind, a, b = "relative", float(m.group(1)) / 100.0, 0.0
        elif r:
            kind, a, b = "absolute", float(r.group(1)), float(r.group(2))
        else:
            raise _bad(name, f"spread of {name}: expected {expected}, got {spec!r}")
    elif isinstance(spec, (tuple, list)) and len(spec) == 2:
        try:
            a, b = (float(x) for x in spec)
        except (TypeError, ValueError):
            raise _bad(name, f"spread of {name}: expected {expected}, got {spec!r}") from None
        kind = "absolute"
    elif isinstance(spec, (int, float, np.integer, np.floating)) and not isinstance(spec, bool):
        kind, a, b = "relative", float(spec), 0.0
    else:
        raise _bad(name, f"spread of {name}: expected {expected}, got {spec!r}")
    if not (math.isfinite(a) and math.isfinite(b)):
        raise _bad(name, f"spread of {name}: must be finite, got {spec!r}")
    if kind == "relative" and not a >= 0:
        raise _bad(name, f"spread of {name}: a relative spread must be >= 0, got {spec!r}")
    return kind, a, b


def _base(base: Any) -> BaseParams:
    if not isinstance(base, BaseParams):
        raise _bad("base", f"base: expected a MuscleParams, MuscleParams4, MuscleParams3 or MuscleParams30 of one muscle, got {type(base).__name__}")
    if base.shape != ():
        raise _bad("base", f"base: expected one muscle (scalar fields), got fields of shape {base.shape}")
    return base


def _n(n: Any) -> int:
    if not (isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 1):
        raise _bad("n", f"n: the number of sets must be an integer >= 1, got {shown_value(n)}")
    # a MemoryError naming n before any draw (not NumPy's "maximum allowed dimension exceeded")
    check_result_size(2 * len(FIELD_INFO_OPENSIM4) * int(n), f"n = {shown_value(n)} parameter sets")
    return int(n)


def _generator(rng: Any) -> np.random.Generator:
    if rng is None or isinstance(rng, np.random.Generator):
        return np.random.default_rng(rng)
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool) and rng >= 0:
        return np.random.default_rng(int(rng))
    raise _bad("rng", f"rng: expected an integer >= 0, a numpy.random.Generator or None, got {rng!r}")


def _fields(base: BaseParams, spread: Any) -> list[str]:
    if not isinstance(spread, Mapping) or not spread:
        raise _bad("spread", f"spread: expected a non-empty mapping of field names to spreads, got {spread!r}")
    type(base)._unknown(spread)
    return [f for f in base.FIELDS if f in spread]


def _check_value(base: BaseParams, field: str, value: float, what: str) -> None:
    try:
        base.replace(**{field: value})
    except ValueError as exc:
        raise _bad(field, f"spread of {field}: {what} {value!r} is not a valid parameter: {exc}") from None


def _bounds(base: BaseParams, spread: Mapping[str, Any], fields: list[str]) -> list[tuple[float, float]]:
    out = []
    for f in fields:
        kind, a, b = parse_spread(f, spread[f])
        v = float(getattr(base, f))
        lo, hi = (v - a * abs(v), v + a * abs(v)) if kind == "relative" else (a, b)
        if not lo <= hi:
            raise _bad(f, f"spread of {f}: low bound {lo!r} > high bound {hi!r}")
        _check_value(base, f, lo, "the low end")
        _check_value(base, f, hi, "the high end")
        out.append((lo, hi))
    return out


def _build(base: BaseParams, fields: list[str], columns: np.ndarray) -> BaseParams:
    """The n sets; a forbidden one is a ParameterError naming the field, the set (``index``) and the value."""
    values = {f: columns[:, j] for j, f in enumerate(fields)}
    try:
        return base.replace(**values)
    except ValueError as exc:
        msg = str(exc).replace(" at index (", " in set (")
        raise ParameterError(f"the sampled parameter sets include an invalid one: {msg}", field=getattr(exc, "field", None),
                             index=getattr(exc, "index", None), value=getattr(exc, "value", None),
                             expected=getattr(exc, "expected", None)) from None


def uniform(base: Any, spread: Mapping[str, Any], n: int, rng: Any = None) -> BaseParams:
    """n sets with each field of ``spread`` drawn uniformly in its interval.

    >>> import thelen
    >>> p = uniform(thelen.MuscleParams(), {"optimal_fiber_length": "±10%"}, 4, rng=1)
    >>> p.shape, bool(((p.optimal_fiber_length >= 0.09) & (p.optimal_fiber_length <= 0.11)).all())
    ((4,), True)
    """
    base = _base(base)
    fields = _fields(base, spread)
    bounds = np.array(_bounds(base, spread, fields))
    n = _n(n)
    u = _generator(rng).random((n, len(fields)))
    return _build(base, fields, bounds[:, 0] + u * (bounds[:, 1] - bounds[:, 0]))


def latin_hypercube(base: Any, spread: Mapping[str, Any], n: int, rng: Any = None) -> BaseParams:
    """n sets on a scrambled Latin hypercube over the fields' intervals (``scipy.stats.qmc``)."""
    base = _base(base)
    fields = _fields(base, spread)
    bounds = np.array(_bounds(base, spread, fields))
    n = _n(n)
    try:
        from scipy.stats import qmc
    except ImportError:
        raise ImportError("latin_hypercube needs scipy: pip install scipy") from None
    lhs = qmc.LatinHypercube(len(fields), rng=_generator(rng))
    u = lhs.random(n)
    return _build(base, fields, bounds[:, 0] + u * (bounds[:, 1] - bounds[:, 0]))


def normal(base: Any, spread: Mapping[str, Any], n: int, rng: Any = None) -> BaseParams:
    """n sets with each field of ``spread`` drawn from a normal distribution.

    A relative spread ``0.1`` is a standard deviation of ``0.1 |base|``
    around the base value; an absolute ``(mean, sd)`` gives both. Draws the
    model forbids are refused (there is no truncation): choose a spread
    small enough, or bounds with ``uniform``.
    """
    base = _base(base)
    fields = _fields(base, spread)
    n = _n(n)
    mean = np.empty(len(fields))
    sd = np.empty(len(fields))
    for j, f in enumerate(fields):
        kind, a, b = parse_spread(f, spread[f])
        v = float(getattr(base, f))
        mean[j], sd[j] = (v, a * abs(v)) if kind == "relative" else (a, b)
        if not sd[j] >= 0:
            raise _bad(f, f"spread of {f}: the standard deviation must be >= 0, got {sd[j]!r}")
        _check_value(base, f, float(mean[j]), "the mean")
    z = _generator(rng).standard_normal((n, len(fields)))
    return _build(base, fields, mean + z * sd)


#: The samplers by name (the CLI's ``--sampler``).
SAMPLERS = {"uniform": uniform, "latin_hypercube": latin_hypercube, "normal": normal}
