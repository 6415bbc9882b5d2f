"""Muscle parameters of the Thelen 2003 model, one class per formulation.

* :class:`MuscleParams`: the ``"opensim2"`` formulation, OpenSim 2.x
  ``Thelen2003Muscle`` (OpenSim 4.x ``Thelen2003Muscle_Deprecated``).
* :class:`MuscleParams4` (also ``thelen.opensim4.MuscleParams``): the
  ``"opensim4"`` formulation, OpenSim 4.x ``Thelen2003Muscle``;
* :class:`MuscleParams3` and :class:`MuscleParams30`: ``"opensim3"`` and
  ``"opensim3.0"``, OpenSim 3.1-3.3's and 3.0's ``Thelen2003Muscle``
  (opensim4's fields, docs/opensim3.md).

The field names are the snake_case of the OpenSim property names:
``Vmax`` is ``vmax``, ``FmaxTendonStrain`` is ``fmax_tendon_strain``,
``KshapeActive`` is ``kshape_active`` and so on. Both classes share
:class:`BaseParams` (validation, broadcasting, ``replace``, ``stack``,
indexing); a set of muscles is always of one formulation.

The rest of this docstring is about ``MuscleParams`` (``"opensim2"``).

Defaults: the per-model constants are those of ``docs/model.md`` §1 (after
John, "Complete Description of the Thelen2003Muscle Model"), which are also
the defaults of OpenSim 2.x and of ``Thelen2003Muscle_Deprecated``. They give no values
for the four per-muscle parameters; their defaults are those of the OpenSim
class constructor (1000 N, 0.1 m, 0.2 m, 0 rad), so that a ``MuscleParams()``
is the same muscle as a default-constructed OpenSim one.

Every field may be an array: a ``MuscleParams`` of arrays is a set of
muscles, and broadcasts against state arrays with NumPy's rules.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, NamedTuple

import numpy as np

from . import _core
from ._numeric import real_array
from .errors import ParameterError

__all__ = [
    "BaseParams",
    "MuscleParams",
    "MuscleParams4",
    "FIELDS",
    "DEFAULTS",
    "FIELDS_OPENSIM4",
    "DEFAULTS_OPENSIM4",
    "FIELD_INFO",
    "FIELD_INFO_OPENSIM4",
    "FieldInfo",
    "FORMULATIONS",
    "params_class",
]

class FieldInfo(NamedTuple):
    """One parameter of a formulation, as the core's table has it
    (``crates/thelen/src/params.rs``, ``crates/thelen/src/opensim4/params.rs``).

    The valid values are finite and from ``lo`` to ``hi`` (each end open or
    closed); ``expected`` says so in words (it completes "must be ...").
    """

    name: str
    symbol: str
    unit: str
    description: str
    default: float
    lo: float
    lo_open: bool
    hi: float
    hi_open: bool
    expected: str
    #: the smallest magnitude of a non-zero value (no subnormal value; more where the curves need it)
    floor: float = 2.2250738585072014e-308
    #: the floor in words (it completes "must be ...")
    floor_expected: str = ""

    def contains(self, v: Any) -> Any:
        """Whether ``v`` (a number or array) is in the range (elementwise; NaN never is)."""
        above = (v > self.lo) if self.lo_open else (v >= self.lo)
        below = (v < self.hi) if self.hi_open else (v <= self.hi)
        return above & below


def _table(rows: Iterable[tuple]) -> dict[str, FieldInfo]:
    return {r[0]: FieldInfo(*r[:5], *r[5]) for r in rows}


#: The parameters of ``"opensim2"``, in the core's order: the one table, from the Rust core.
FIELD_INFO: dict[str, FieldInfo] = _table(_core.PARAMS)
#: The parameters of ``"opensim4"``, in the core's order.
FIELD_INFO_OPENSIM4: dict[str, FieldInfo] = _table(_core.PARAMS_OPENSIM4)

#: Field order, the core's (``crates/thelen/src/params.rs``).
FIELDS: tuple[str, ...] = tuple(FIELD_INFO)

#: Default value of each field (see the module docstring and ``FIELD_INFO``).
DEFAULTS: dict[str, float] = {k: f.default for k, f in FIELD_INFO.items()}


def _rules(info: dict[str, FieldInfo]) -> dict[str, tuple[Any, str]]:
    """(predicate, description) per field; the description completes "must be ..."."""
    return {k: (f.contains, f.expected) for k, f in info.items()}


_RULES: dict[str, tuple[Any, str]] = _rules(FIELD_INFO)

#: The core's floor of each field (the same in every formulation): (floor, words); docs/reliability.md.
_FLOORS: dict[str, tuple[float, str]] = {
    k: (f.floor, f.floor_expected) for info in (FIELD_INFO_OPENSIM4, FIELD_INFO) for k, f in info.items()
}


def _field_error(cls: type, name: str, arr: np.ndarray, bad: np.ndarray, expected: str) -> ParameterError:
    """The ParameterError of the first ``bad`` value of field ``name``."""
    index = tuple(int(i) for i in np.argwhere(bad)[0]) if arr.ndim else None
    value = float(arr[index] if index is not None else arr)
    where = "" if index is None else f" at index {index}"
    return ParameterError(f"{cls.__name__}.{name} must be {expected}, got {value!r}{where}", field=name, index=index, value=value, expected=expected)


def _check_field(cls: type[BaseParams], name: str, value: Any) -> np.ndarray:
    arr = real_array(f"{cls.__name__}.{name}", value, "a real, finite number or array")  # no complex, masked, None, str
    bad = ~np.isfinite(arr)
    if bad.any():
        raise _field_error(cls, name, arr, bad, "finite")
    ok, what = cls._RULES[name]
    good = np.asarray(ok(arr))
    if not good.all():
        raise _field_error(cls, name, arr, ~good, what)
    floor, floor_what = _FLOORS.get(name, (FieldInfo._field_defaults["floor"], ""))
    small = (arr != 0) & (np.abs(arr) < floor)
    if small.any():  # a subnormal value, or one the curves cannot be computed with
        raise _field_error(cls, name, arr, small, floor_what)
    arr = arr.copy()
    arr.flags.writeable = False
    return arr


class BaseParams:
    """What the parameter classes of every formulation share.

    A subclass sets ``FORMULATION`` (``"opensim2"`` or ``"opensim4"``),
    ``FIELDS`` (in the core's order), ``DEFAULTS`` and ``_RULES`` (a
    predicate and the words completing "must be ..." per field).
    """

    FORMULATION: str = ""
    FIELDS: tuple[str, ...] = ()
    DEFAULTS: dict[str, float] = {}
    _RULES: dict[str, tuple[Any, str]] = {}

    __slots__ = ("_values", "_shape")

    def _init(self, given: Mapping[str, Any]) -> None:
        cls = type(self)
        values = {name: _check_field(cls, name, given[name]) for name in cls.FIELDS}
        cls._check_together(values)
        try:
            shape = np.broadcast_shapes(*(v.shape for v in values.values()))
        except ValueError as exc:
            shapes = {k: v.shape for k, v in values.items() if v.shape}
            raise ValueError(f"{cls.__name__} fields do not broadcast together: {shapes}") from exc
        object.__setattr__(self, "_values", values)
        object.__setattr__(self, "_shape", shape)

    @classmethod
    def _check_together(cls, values: dict[str, np.ndarray]) -> None:
        """Rules that tie fields together (none by default)."""

    @property
    def formulation(self) -> str:
        """``"opensim2"``, ``"opensim3"``, ``"opensim3.0"`` or ``"opensim4"``."""
        return self.FORMULATION

    # -- access -------------------------------------------------------------
    def __getattr__(self, name: str) -> Any:
        cls = type(self)
        if name in cls.FIELDS:
            v = self._values[name]
            return float(v) if v.ndim == 0 else v
        hint = _OTHER_NAME.get((family(cls.FORMULATION), name))
        extra = f" ({hint})" if hint else ""
        raise AttributeError(f"{cls.__name__} ({cls.FORMULATION}) has no field {name!r}{extra}; fields are {', '.join(cls.FIELDS)}")

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable; use .replace(**changes)")

    def __dir__(self) -> list[str]:
        return sorted(set(super().__dir__()) | set(self.FIELDS))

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
            raise TypeError(f"a {type(self).__name__} of scalars is one muscle and has no len()")
        return self._shape[0]

    def as_dict(self) -> dict[str, Any]:
        """The fields as a dict: floats for scalars, read-only arrays otherwise."""
        return {name: getattr(self, name) for name in self.FIELDS}

    def arrays(self, shape: tuple[int, ...] | None = None) -> dict[str, np.ndarray]:
        """Each field broadcast to ``shape`` (default: the params' own shape)."""
        shape = self._shape if shape is None else shape
        return {k: np.broadcast_to(v, shape) for k, v in self._values.items()}

    @classmethod
    def _unknown(cls, names: Iterable[str]) -> None:
        unknown = sorted(set(names) - set(cls.FIELDS))
        if unknown:
            hints = [f"{n} ({_OTHER_NAME[(family(cls.FORMULATION), n)]})" for n in unknown if (family(cls.FORMULATION), n) in _OTHER_NAME]
            extra = f"; {'; '.join(hints)}" if hints else ""
            raise ValueError(
                f"{cls.__name__} ({cls.FORMULATION}) has no field(s) {unknown}{extra}; fields are {', '.join(cls.FIELDS)}"
            )

    def replace(self, **changes: Any) -> "BaseParams":
        """A copy with some fields changed (validated like the constructor)."""
        self._unknown(changes)
        kw = {k: self._values[k] for k in self.FIELDS}
        kw.update(changes)
        return type(self)(**kw)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "BaseParams":
        """Build from a mapping of field names (missing fields take their defaults)."""
        cls._unknown(values)
        return cls(**dict(values))

    @classmethod
    def stack(cls, muscles: Iterable["BaseParams"]) -> "BaseParams":
        """A set of N muscles (fields of shape (N,)) from N single muscles of this formulation."""
        muscles = list(muscles)
        if not muscles:
            raise ValueError(f"{cls.__name__}.stack needs at least one muscle")
        for i, m in enumerate(muscles):
            if isinstance(m, BaseParams) and type(m) is not cls:
                raise ValueError(
                    f"{cls.__name__}.stack: item {i} is of formulation {m.formulation!r}, not {cls.FORMULATION!r} "
                    "(a set of muscles is of one formulation)"
                )
            if not isinstance(m, cls) or m.shape != ():
                raise ValueError(f"{cls.__name__}.stack: item {i} is not a single-muscle {cls.__name__}")
        return cls(**{k: np.array([m._values[k] for m in muscles]) for k in cls.FIELDS})

    def __getitem__(self, index: Any) -> "BaseParams":
        if not self._shape:
            raise TypeError(f"a {type(self).__name__} of scalars is one muscle and cannot be indexed")
        full = self.arrays()
        return type(self)(**{k: np.array(v[index]) for k, v in full.items()})

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, BaseParams):
            return NotImplemented
        if type(other) is not type(self):
            return False
        return all(
            np.array_equal(np.broadcast_to(self._values[k], self._shape), np.broadcast_to(other._values[k], other._shape))
            for k in self.FIELDS
        ) and self._shape == other._shape

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        parts = []
        for k in self.FIELDS:
            v = self._values[k]
            if v.ndim == 0:
                parts.append(f"{k}={float(v)!r}")
            else:
                parts.append(f"{k}=array(shape={v.shape})")
        return f"{type(self).__name__}(" + ", ".join(parts) + ")"

    def __reduce__(self):
        return (type(self).from_dict, ({k: self._values[k] for k in self.FIELDS},))


class MuscleParams(BaseParams):
    """Parameters of one ``"opensim2"`` muscle (OpenSim 2.x ``Thelen2003Muscle``,
    4.x ``Thelen2003Muscle_Deprecated``), or of a set of muscles when fields
    are arrays.

    >>> p = MuscleParams(max_isometric_force=3549.0, optimal_fiber_length=0.05,
    ...                  tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363)
    >>> p.vmax, p.flen, p.shape, p.formulation
    (10.0, 1.8, (), 'opensim2')
    >>> MuscleParams(flen=1.0)
    Traceback (most recent call last):
    ...
    thelen.errors.ParameterError: MuscleParams.flen must be > 1, got 1.0
    """

    FORMULATION = "opensim2"
    FIELDS = FIELDS
    DEFAULTS = DEFAULTS
    _RULES = _RULES
    __slots__ = ()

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
        self._init(locals())


#: Field order of ``"opensim4"``, the core's (``crates/thelen/src/opensim4/params.rs``).
FIELDS_OPENSIM4: tuple[str, ...] = tuple(FIELD_INFO_OPENSIM4)

#: OpenSim 4.6's defaults of ``Thelen2003Muscle`` (docs/opensim4.md §1).
DEFAULTS_OPENSIM4: dict[str, float] = {k: f.default for k, f in FIELD_INFO_OPENSIM4.items()}

#: SimTK's SignificantReal (eps^(7/8)): OpenSim's "not zero".
SIGNIFICANT_REAL: float = _core.SIGNIFICANT_REAL

_RULES_OPENSIM4: dict[str, tuple[Any, str]] = _rules(FIELD_INFO_OPENSIM4)


class MuscleParams4(BaseParams):
    """Parameters of one ``"opensim4"`` muscle (OpenSim 3.x/4.x
    ``Thelen2003Muscle``), or of a set of muscles when fields are arrays.

    Defaults are OpenSim 4.6's; the validity rules are those OpenSim 4.6
    enforces when it finalizes a model (docs/opensim4.md §1), plus
    ``minimum_activation < 1``.

    >>> p = MuscleParams4(max_isometric_force=3549.0, optimal_fiber_length=0.05,
    ...                   tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363)
    >>> p.max_contraction_velocity, p.flen, p.formulation
    (10.0, 1.4, 'opensim4')
    >>> MuscleParams4(fv_linear_extrap_threshold=0.5)
    Traceback (most recent call last):
    ...
    thelen.errors.ParameterError: MuscleParams4.fv_linear_extrap_threshold must be > 1/flen, got 0.5 (flen = 1.4)
    """

    FORMULATION = "opensim4"
    FIELDS = FIELDS_OPENSIM4
    DEFAULTS = DEFAULTS_OPENSIM4
    _RULES = _RULES_OPENSIM4
    __slots__ = ()

    def __init__(
        self,
        max_isometric_force: Any = DEFAULTS_OPENSIM4["max_isometric_force"],
        optimal_fiber_length: Any = DEFAULTS_OPENSIM4["optimal_fiber_length"],
        tendon_slack_length: Any = DEFAULTS_OPENSIM4["tendon_slack_length"],
        pennation_angle_at_optimal: Any = DEFAULTS_OPENSIM4["pennation_angle_at_optimal"],
        activation_time_constant: Any = DEFAULTS_OPENSIM4["activation_time_constant"],
        deactivation_time_constant: Any = DEFAULTS_OPENSIM4["deactivation_time_constant"],
        max_contraction_velocity: Any = DEFAULTS_OPENSIM4["max_contraction_velocity"],
        minimum_activation: Any = DEFAULTS_OPENSIM4["minimum_activation"],
        fmax_tendon_strain: Any = DEFAULTS_OPENSIM4["fmax_tendon_strain"],
        fmax_muscle_strain: Any = DEFAULTS_OPENSIM4["fmax_muscle_strain"],
        kshape_active: Any = DEFAULTS_OPENSIM4["kshape_active"],
        kshape_passive: Any = DEFAULTS_OPENSIM4["kshape_passive"],
        af: Any = DEFAULTS_OPENSIM4["af"],
        flen: Any = DEFAULTS_OPENSIM4["flen"],
        fv_linear_extrap_threshold: Any = DEFAULTS_OPENSIM4["fv_linear_extrap_threshold"],
        maximum_pennation_angle: Any = DEFAULTS_OPENSIM4["maximum_pennation_angle"],
    ) -> None:
        self._init(locals())

    @classmethod
    def _check_together(cls, values: dict[str, np.ndarray]) -> None:
        theta, flen = np.broadcast_arrays(values["fv_linear_extrap_threshold"], values["flen"])
        bad = ~(theta > 1.0 / flen)
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0]) if bad.ndim else ()
            where = f" at index {idx}" if idx else ""
            raise ParameterError(
                f"{cls.__name__}.fv_linear_extrap_threshold must be > 1/flen, got {float(theta[idx])!r} "
                f"(flen = {float(flen[idx])!r}){where}",
                field="fv_linear_extrap_threshold",
                index=idx if bad.ndim else None,
                value=float(theta[idx]),
                expected="> 1/flen",
            )


class MuscleParams3(MuscleParams4):
    """Parameters of one ``"opensim3"`` muscle (OpenSim 3.1, 3.2 and 3.3
    ``Thelen2003Muscle``), or of a set of muscles when fields are arrays.

    The fields, defaults and validity rules are :class:`MuscleParams4`'s:
    OpenSim 3.x had the same properties and defaults (``minimum_activation``
    and ``maximum_pennation_angle`` were fixed at 0.01 and acos(0.1), which
    thelen keeps as fields), and thelen checks them as 4.6 does where 3.x
    checked only some (docs/opensim3.md §1). What differs is the model:
    the excitation is clamped to [minimum_activation, 1] in the activation
    dynamics (docs/opensim3.md §2).

    >>> MuscleParams3(max_isometric_force=3549.0).formulation
    'opensim3'
    """

    FORMULATION = "opensim3"
    __slots__ = ()


class MuscleParams30(MuscleParams4):
    """Parameters of one ``"opensim3.0"`` muscle (OpenSim 3.0
    ``Thelen2003Muscle``), or of a set of muscles when fields are arrays:
    :class:`MuscleParams4`'s fields, defaults and rules, with OpenSim 3.0's
    activation dynamics (a rescaled activation, docs/opensim3.md §2).

    >>> MuscleParams30().formulation
    'opensim3.0'
    """

    FORMULATION = "opensim3.0"
    __slots__ = ()


#: The parameter class of each formulation.
FORMULATIONS: dict[str, type[BaseParams]] = {
    "opensim2": MuscleParams,
    "opensim3": MuscleParams3,
    "opensim3.0": MuscleParams30,
    "opensim4": MuscleParams4,
}

#: The formulations that share opensim4's parameters, outputs and domain
#: (OpenSim 3.x's differ from it only in the activation dynamics and the
#: initialisation, docs/opensim3.md).
OPENSIM4_FAMILY: frozenset[str] = frozenset({"opensim3", "opensim3.0", "opensim4"})


def family(formulation: str) -> str:
    """``"opensim4"`` for opensim3, opensim3.0 and opensim4 (one parameter
    set, one list of outputs, one domain), else ``formulation``."""
    return "opensim4" if formulation in OPENSIM4_FAMILY else formulation

# a field of the other formulation, and what to use instead
_OTHER_NAME: dict[tuple[str, str], str] = {
    ("opensim4", "vmax"): "opensim4 has max_contraction_velocity instead",
    ("opensim4", "vmax0"): "opensim4 scales the velocity by 0.25 + 0.75 a instead",
    ("opensim4", "damping"): "opensim4 has no damping",
    ("opensim2", "max_contraction_velocity"): "opensim2 has vmax and vmax0 instead",
    ("opensim2", "minimum_activation"): "only opensim4 has it",
    ("opensim2", "fv_linear_extrap_threshold"): "opensim2 extrapolates above 0.95, fixed",
    ("opensim2", "maximum_pennation_angle"): "only opensim4 has it",
}


def params_class(formulation: str) -> type[BaseParams]:
    """The parameter class of ``formulation`` (``"opensim2"``, ``"opensim3"``, ``"opensim3.0"`` or ``"opensim4"``)."""
    try:
        return FORMULATIONS[formulation]
    except (KeyError, TypeError):
        raise ValueError(f"formulation must be one of {', '.join(map(repr, FORMULATIONS))}, got {formulation!r}") from None
