"""Muscle parameters of the Thelen 2003 model.

The field names are the snake_case of the OpenSim property names of
``Thelen2003Muscle`` (OpenSim 2.x) / ``Thelen2003Muscle_Deprecated``
(OpenSim 4.x): ``Vmax`` is ``vmax``, ``FmaxTendonStrain`` is
``fmax_tendon_strain``, ``KshapeActive`` is ``kshape_active`` and so on.

Defaults: the per-model constants are the seed's (John, "Complete
Description of the Thelen2003Muscle Model"), which are also the defaults of
OpenSim 2.x and of ``Thelen2003Muscle_Deprecated``. The seed gives no values
for the four per-muscle parameters; their defaults are those of the OpenSim
class constructor (1000 N, 0.1 m, 0.2 m, 0 rad), so that a ``MuscleParams()``
is the same muscle as a default-constructed OpenSim one.

Every field may be an array: a ``MuscleParams`` of arrays is a set of
muscles, and broadcasts against state arrays with NumPy's rules.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping

import numpy as np

__all__ = ["MuscleParams", "FIELDS", "DEFAULTS"]

#: Field order, shared with the Rust core (``crates/thelen/src/params.rs``).
FIELDS: tuple[str, ...] = (
    "max_isometric_force",
    "optimal_fiber_length",
    "tendon_slack_length",
    "pennation_angle_at_optimal",
    "activation_time_constant",
    "deactivation_time_constant",
    "vmax",
    "vmax0",
    "fmax_tendon_strain",
    "fmax_muscle_strain",
    "kshape_active",
    "kshape_passive",
    "damping",
    "af",
    "flen",
)

#: Default value of each field (see the module docstring).
DEFAULTS: dict[str, float] = {
    "max_isometric_force": 1000.0,  # N (OpenSim constructor)
    "optimal_fiber_length": 0.1,  # m (OpenSim constructor)
    "tendon_slack_length": 0.2,  # m (OpenSim constructor)
    "pennation_angle_at_optimal": 0.0,  # rad (OpenSim constructor)
    "activation_time_constant": 0.01,  # s, seed: tau_act = 10 ms
    "deactivation_time_constant": 0.04,  # s, seed: tau_deact = 40 ms
    "vmax": 10.0,  # optimal fiber lengths/s at full activation, seed: 5 + 5a
    "vmax0": 5.0,  # optimal fiber lengths/s at zero activation
    "fmax_tendon_strain": 0.033,  # seed: eps_0^T
    "fmax_muscle_strain": 0.6,  # seed: eps_0^M
    "kshape_active": 0.5,  # seed: gamma
    "kshape_passive": 4.0,  # seed: k^PE
    "damping": 0.05,  # seed: xi
    "af": 0.3,  # seed: A_f
    "flen": 1.8,  # seed: F_len^M
}

# (predicate, description) per field; the description completes "must be ...".
_POSITIVE = (lambda v: v > 0, "> 0")
_RULES: dict[str, tuple[Any, str]] = {
    "max_isometric_force": _POSITIVE,
    "optimal_fiber_length": _POSITIVE,
    "tendon_slack_length": _POSITIVE,
    "pennation_angle_at_optimal": (
        lambda v: (v >= 0) & (v < math.pi / 2),
        "in [0, pi/2) rad",
    ),
    "activation_time_constant": _POSITIVE,
    "deactivation_time_constant": _POSITIVE,
    "vmax": _POSITIVE,
    "vmax0": _POSITIVE,
    "fmax_tendon_strain": _POSITIVE,
    "fmax_muscle_strain": _POSITIVE,
    "kshape_active": _POSITIVE,
    "kshape_passive": _POSITIVE,
    "damping": (lambda v: v >= 0, ">= 0"),
    "af": _POSITIVE,
    "flen": (lambda v: v > 1, "> 1"),
}


def _check_field(name: str, value: Any) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"MuscleParams.{name}: not a number ({value!r})") from exc
    bad = ~np.isfinite(arr)
    if bad.any():
        first = arr[bad].flat[0] if arr.ndim else arr
        where = "" if arr.ndim == 0 else f" at index {tuple(int(i) for i in np.argwhere(bad)[0])}"
        raise ValueError(f"MuscleParams.{name} must be finite, got {float(first)!r}{where}")
    ok, what = _RULES[name]
    good = np.asarray(ok(arr))
    if not good.all():
        idx = np.argwhere(~good)[0] if arr.ndim else ()
        first = arr[tuple(idx)] if arr.ndim else arr
        where = "" if arr.ndim == 0 else f" at index {tuple(int(i) for i in idx)}"
        raise ValueError(f"MuscleParams.{name} must be {what}, got {float(first)!r}{where}")
    arr = arr.copy()
    arr.flags.writeable = False
    return arr


class MuscleParams:
    """Parameters of one muscle, or of a set of muscles when fields are arrays.

    >>> p = MuscleParams(max_isometric_force=3549.0, optimal_fiber_length=0.05,
    ...                  tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363)
    >>> p.vmax, p.flen, p.shape
    (10.0, 1.8, ())
    >>> MuscleParams(flen=1.0)
    Traceback (most recent call last):
    ...
    ValueError: MuscleParams.flen must be > 1, got 1.0
    """

    __slots__ = ("_values", "_shape")

    def __init__(
        self,
        max_isometric_force: Any = DEFAULTS["max_isometric_force"],
        optimal_fiber_length: Any = DEFAULTS["optimal_fiber_length"],
        tendon_slack_length: Any = DEFAULTS["tendon_slack_length"],
        pennation_angle_at_optimal: Any = DEFAULTS["pennation_angle_at_optimal"],
        activation_time_constant: Any = DEFAULTS["activation_time_constant"],
        deactivation_time_constant: Any = DEFAULTS["deactivation_time_constant"],
        vmax: Any = DEFAULTS["vmax"],
        vmax0: Any = DEFAULTS["vmax0"],
        fmax_tendon_strain: Any = DEFAULTS["fmax_tendon_strain"],
        fmax_muscle_strain: Any = DEFAULTS["fmax_muscle_strain"],
        kshape_active: Any = DEFAULTS["kshape_active"],
        kshape_passive: Any = DEFAULTS["kshape_passive"],
        damping: Any = DEFAULTS["damping"],
        af: Any = DEFAULTS["af"],
        flen: Any = DEFAULTS["flen"],
    ) -> None:
        given = locals()
        values = {name: _check_field(name, given[name]) for name in FIELDS}
        try:
            shape = np.broadcast_shapes(*(v.shape for v in values.values()))
        except ValueError as exc:
            shapes = {k: v.shape for k, v in values.items() if v.shape}
            raise ValueError(f"MuscleParams fields do not broadcast together: {shapes}") from exc
        object.__setattr__(self, "_values", values)
        object.__setattr__(self, "_shape", shape)

    # -- access -------------------------------------------------------------
    def __getattr__(self, name: str) -> Any:
        if name in FIELDS:
            v = self._values[name]
            return float(v) if v.ndim == 0 else v
        raise AttributeError(f"MuscleParams has no field {name!r}; fields are {', '.join(FIELDS)}")

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("MuscleParams is immutable; use .replace(**changes)")

    def __dir__(self) -> list[str]:
        return sorted(set(super().__dir__()) | set(FIELDS))

    @property
    def shape(self) -> tuple[int, ...]:
        """Broadcast shape of the fields: () for one muscle."""
        return self._shape

    @property
    def size(self) -> int:
        """Number of muscles (1 for scalar fields)."""
        return math.prod(self._shape)

    def __len__(self) -> int:
        if not self._shape:
            raise TypeError("a MuscleParams of scalars is one muscle and has no len()")
        return self._shape[0]

    def as_dict(self) -> dict[str, Any]:
        """The fields as a dict: floats for scalars, read-only arrays otherwise."""
        return {name: getattr(self, name) for name in FIELDS}

    def arrays(self, shape: tuple[int, ...] | None = None) -> dict[str, np.ndarray]:
        """Each field broadcast to ``shape`` (default: the params' own shape)."""
        shape = self._shape if shape is None else shape
        return {k: np.broadcast_to(v, shape) for k, v in self._values.items()}

    def replace(self, **changes: Any) -> "MuscleParams":
        """A copy with some fields changed (validated like the constructor)."""
        unknown = set(changes) - set(FIELDS)
        if unknown:
            raise ValueError(f"MuscleParams has no field(s) {sorted(unknown)}; fields are {', '.join(FIELDS)}")
        kw = {k: self._values[k] for k in FIELDS}
        kw.update(changes)
        return MuscleParams(**kw)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "MuscleParams":
        """Build from a mapping of field names (missing fields take their defaults)."""
        unknown = set(values) - set(FIELDS)
        if unknown:
            raise ValueError(f"MuscleParams has no field(s) {sorted(unknown)}; fields are {', '.join(FIELDS)}")
        return cls(**dict(values))

    @classmethod
    def stack(cls, muscles: Iterable["MuscleParams"]) -> "MuscleParams":
        """A set of N muscles (fields of shape (N,)) from N single muscles."""
        muscles = list(muscles)
        if not muscles:
            raise ValueError("MuscleParams.stack needs at least one muscle")
        for i, m in enumerate(muscles):
            if not isinstance(m, MuscleParams) or m.shape != ():
                raise ValueError(f"MuscleParams.stack: item {i} is not a single-muscle MuscleParams")
        return cls(**{k: np.array([m._values[k] for m in muscles]) for k in FIELDS})

    def __getitem__(self, index: Any) -> "MuscleParams":
        if not self._shape:
            raise TypeError("a MuscleParams of scalars is one muscle and cannot be indexed")
        full = self.arrays()
        return MuscleParams(**{k: np.array(v[index]) for k, v in full.items()})

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MuscleParams):
            return NotImplemented
        return all(
            np.array_equal(np.broadcast_to(self._values[k], self._shape), np.broadcast_to(other._values[k], other._shape))
            for k in FIELDS
        ) and self._shape == other._shape

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        parts = []
        for k in FIELDS:
            v = self._values[k]
            if v.ndim == 0:
                parts.append(f"{k}={float(v)!r}")
            else:
                parts.append(f"{k}=array(shape={v.shape})")
        return "MuscleParams(" + ", ".join(parts) + ")"

    def __reduce__(self):
        return (MuscleParams.from_dict, ({k: self._values[k] for k in FIELDS},))
