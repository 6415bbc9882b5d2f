"""The model at one instant: ``evaluate`` and ``derivatives``.

Both run in the Rust core (``thelen._core``) on whole arrays with the
interpreter released; ``thelen.reference`` holds the literal NumPy
transcription of docs/model.md that they are tested against.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Iterator

import math

import numpy as np

from . import _core
from ._broadcast import as_float, as_params, broadcast_shape, check_result_size, check_threads, column, param_columns, param_vector
from .errors import ThelenError
from .params import BaseParams

__all__ = ["evaluate", "derivatives", "Evaluation", "Quantities", "OUTPUTS", "OUTPUTS_OPENSIM4"]

#: The quantities of an Evaluation of an ``"opensim2"`` muscle, in the core's order.
OUTPUTS: tuple[str, ...] = tuple(_core.OUTPUTS)
#: The quantities of an Evaluation of an ``"opensim4"`` muscle (each an OpenSim 4.6 getter).
OUTPUTS_OPENSIM4: tuple[str, ...] = tuple(_core.OUTPUTS_OPENSIM4)
#: The quantities of each formulation.
#: (OpenSim 3.x's formulations report opensim4's, docs/opensim3.md).
OUTPUTS_OF: dict[str, tuple[str, ...]] = {
    "opensim2": OUTPUTS,
    "opensim3": OUTPUTS_OPENSIM4,
    "opensim3.0": OUTPUTS_OPENSIM4,
    "opensim4": OUTPUTS_OPENSIM4,
}

_UNITS = {
    "norm_fiber_length": "optimal fiber lengths",
    "pennation_angle": "rad",
    "cos_pennation": "",
    "tendon_length": "m",
    "tendon_strain": "",
    "norm_tendon_force": "max isometric forces",
    "tendon_force": "N",
    "active_force_length": "",
    "passive_force_length": "max isometric forces",
    "active_fiber_force": "N",
    "passive_fiber_force": "N",
    "contractile_force": "N",
    "force_velocity": "",
    "max_contraction_velocity": "m/s",
    "norm_fiber_velocity": "max contraction velocities",
    "fiber_velocity": "m/s",
    "activation_rate": "1/s",
    # opensim4 only
    "clamped_activation": "",
    "clamped_fiber_length": "m",
    "fiber_length_along_tendon": "m",
    "fiber_force": "N",
    "fiber_force_along_tendon": "N",
    "active_fiber_force_along_tendon": "N",
    "passive_fiber_force_along_tendon": "N",
    "fiber_velocity_along_tendon": "m/s",
    "pennation_angular_velocity": "rad/s",
    "tendon_velocity": "m/s",
    "fiber_stiffness": "N/m",
    "fiber_stiffness_along_tendon": "N/m",
    "tendon_stiffness": "N/m",
    "muscle_stiffness": "N/m",
    "fiber_active_power": "W",
    "fiber_passive_power": "W",
    "tendon_power": "W",
    "muscle_power": "W",
    "at_minimum_length": "(1 = yes)",
    "fiber_clamped": "(1 = yes)",
}


class Rows(Mapping):
    """Named quantities as the rows of one (Q, n) array, each viewed in
    ``shape`` when first read (a result of many quantities costs one array,
    not one per quantity)."""

    __slots__ = ("_index", "_rows", "_shape", "_seen")

    def __init__(self, names: tuple[str, ...] | dict[str, int], rows: np.ndarray, shape: tuple[int, ...]) -> None:
        self._index = names if isinstance(names, dict) else {k: i for i, k in enumerate(names)}
        self._rows = rows
        self._shape = shape
        self._seen: dict[str, np.ndarray] = {}

    def __getitem__(self, name: str) -> np.ndarray:
        v = self._seen.get(name)
        if v is None:
            v = self._seen[name] = self._rows[self._index[name]].reshape(self._shape)
        return v

    def __iter__(self) -> Iterator[str]:
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)

    def __contains__(self, name: object) -> bool:
        return name in self._index


class Quantities:
    """Named arrays of one computation, read as attributes or by key."""

    __slots__ = ("_data",)

    def _missing(self, name: str) -> AttributeError:
        return AttributeError(f"{type(self).__name__} has no quantity {name!r}; quantities are {', '.join(self._data)}")

    def __getattr__(self, name: str) -> np.ndarray:
        if name.startswith("__") or name == "_data":
            raise AttributeError(name)
        try:
            return self._data[name]
        except KeyError:
            raise self._missing(name) from None

    def __getitem__(self, name: str) -> np.ndarray:
        return self._data[name]

    def __contains__(self, name: object) -> bool:
        return name in self._data

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def keys(self):
        return self._data.keys()

    def as_dict(self) -> dict[str, np.ndarray]:
        return dict(self._data)

    def __dir__(self) -> list[str]:
        return sorted(set(super().__dir__()) | set(self._data))


class Evaluation(Quantities):
    """Every quantity of the model at one instant, as NumPy arrays of one shape.

    Attributes (symbols of docs/model.md in brackets):

    - ``norm_fiber_length`` [lM/l0]
    - ``pennation_angle`` [alpha, rad], ``cos_pennation`` [cos alpha]
    - ``tendon_length`` [lT = lMT - lM cos alpha, m], ``tendon_strain`` [eT = lT/lTs - 1]
    - ``norm_tendon_force`` [F^T/F0], ``tendon_force`` [F^T = F^MT, N]
    - ``active_force_length`` [fl], ``passive_force_length`` [F^PE/F0]
    - ``active_fiber_force`` [Fa = a F0 fl, N], ``passive_fiber_force`` [F^PE, N]
    - ``contractile_force`` [F^CE = F^T/cos alpha - F^PE, N]
    - ``force_velocity`` [F^CE / Fa, with Fa's activation floored at 1e-6 as in
      the inverse force-velocity; a fiber so long that Fa underflows (fl =
      exp(-(lM/l0 - 1)^2 / kshape_active) below about 1e-300, lM/l0 beyond
      about 1 + sqrt(690 kshape_active), 19.6 optimal fiber lengths at the
      default 0.5) makes it infinite: ``evaluate`` refuses such a state with
      a ValueError naming fiber_length]
    - ``max_contraction_velocity`` [Vmax = (Vmax0 + a (Vmax - Vmax0)) l0, m/s]
    - ``norm_fiber_velocity`` [in units of that Vmax], ``fiber_velocity`` [m/s]
    - ``activation_rate`` [da/dt, 1/s], only when an excitation was given.

    At alpha = pi/2 (fiber no longer than the muscle width) F^CE divides by
    zero: ``contractile_force`` and ``force_velocity`` are NaN there, by
    definition, and the fiber velocity is zero if the normalized tendon force
    is below sqrt(machine epsilon), else the muscle-tendon speed (rigid
    tendon), as ``docs/model.md`` reads the implementation.
    """

    __slots__ = ("shape",)

    def __init__(self, data: Mapping[str, np.ndarray], shape: tuple[int, ...]) -> None:
        self._data = data
        self.shape = shape

    def _missing(self, name: str) -> AttributeError:
        if name == "activation_rate":
            return AttributeError("activation_rate needs an excitation: evaluate(..., excitation=u)")
        return super()._missing(name)

    def __repr__(self) -> str:
        if self.shape == ():
            rows = [f"  {k} = {float(v):.10g} {_UNITS.get(k, '')}".rstrip() for k, v in self._data.items()]
            return "Evaluation(\n" + "\n".join(rows) + "\n)"
        return f"Evaluation(shape={self.shape}, quantities: {', '.join(self._data)})"


#: Each formulation's quantities by row of the core's outputs, with and without the
#: activation rate (which needs an excitation).
_INDEX = {
    (f, with_rate): {k: i for i, k in enumerate(names) if with_rate or k != "activation_rate"}
    for f, names in OUTPUTS_OF.items()
    for with_rate in (True, False)
}

#: What each state argument must be, for the messages of a wrong type (the ranges are the core's checks).
_EXPECTED = {
    "activation": "a number or array of activations in [0, 1]",
    "fiber_length": "a number or array of fiber lengths in m, > 0",
    "mtu_length": "a number or array of muscle-tendon lengths in m, > 0",
    "excitation": "a number or array of excitations in [0, 1]",
    "mtu_speed": "a finite number or array of muscle-tendon speeds in m/s",
}


def _states(optional: tuple[str, ...] = (), **named: Any) -> dict[str, np.ndarray]:
    """The state arguments as float64 arrays; None only for the optional ones (then left out)."""
    return {k: as_float(k, v, _EXPECTED[k]) for k, v in named.items() if v is not None or k not in optional}


def evaluate(
    params: Any,
    activation: Any,
    fiber_length: Any,
    mtu_length: Any,
    excitation: Any = None,
    mtu_speed: Any = 0.0,
    *,
    threads: int | None = None,
) -> Evaluation:
    """The model at one instant, for scalars or arrays (NumPy broadcasting).

    Parameters
    ----------
    params : MuscleParams, MuscleParams4, MuscleParams3 or MuscleParams30
        One muscle, or a set of muscles (fields of shape (N,) broadcast
        against the states); its class picks the formulation and the
        quantities (``OUTPUTS`` / ``OUTPUTS_OPENSIM4``, which OpenSim 3.x's
        formulations report too).
    activation : array_like
        a: in [0, 1] for opensim2; any finite value for opensim4 (the model
        uses clamp(a, a_min, 1)).
    fiber_length : array_like
        lM in m, > 0.
    mtu_length : array_like
        lMT in m, > 0, at least the fiber's projection lM cos(alpha).
    excitation : array_like, optional
        u: in [0, 1] for opensim2, any finite value for opensim4 (used as
        given); gives ``activation_rate``.
    mtu_speed : array_like
        d lMT/dt in m/s; opensim2 uses it only at pennation pi/2 (see
        ``Evaluation``), opensim4 for the tendon velocity, the powers and the
        fiber clamp.
    threads : int, optional
        Worker threads, in [1, thelen.MAX_THREADS] (default: all cores).

    Returns
    -------
    Evaluation
        Every quantity as arrays in the broadcast shape.

    Raises
    ------
    thelen.errors.InputError
        (a ValueError) An input outside its domain, naming the input, the
        value and the index (attributes ``field``, ``value``, ``index``).
    """
    if (
        isinstance(params, BaseParams) and not params.shape and type(activation) is float and type(fiber_length) is float
        and type(mtu_length) is float and (excitation is None or type(excitation) is float)
        and (type(mtu_speed) is float or (type(mtu_speed) is int and mtu_speed == 0)) and threads is None
    ):
        # the lean path of one state of one muscle: the same computation, no broadcasting
        try:
            rows = _core.evaluate_one(params.formulation, param_vector(params), activation, fiber_length, mtu_length,
                                      excitation, float(mtu_speed))
        except ThelenError as exc:
            raise exc._located(()) from None
        return Evaluation(Rows(_INDEX[params.formulation, excitation is not None], rows, ()), ())
    params = as_params(params)
    states = _states(("excitation",), activation=activation, fiber_length=fiber_length, mtu_length=mtu_length, excitation=excitation, mtu_speed=mtu_speed)
    shape = broadcast_shape(states, params)
    n = math.prod(shape)
    check_result_size(len(OUTPUTS_OF[params.formulation]) * n, f"evaluate ({n} states)")
    cols = {k: column(v, shape) for k, v in states.items()}
    outputs = OUTPUTS_OF[params.formulation]
    if n == 0:
        names = outputs if excitation is not None else outputs[:-1]
        return Evaluation({k: np.empty(shape) for k in names}, shape)
    try:
        outs = _core.evaluate(
            params.formulation,
            param_columns(params, shape),
            cols["activation"],
            cols["fiber_length"],
            cols["mtu_length"],
            cols.get("excitation"),
            cols["mtu_speed"],
            n,
            check_threads(threads),
        )
    except ThelenError as exc:  # the core's typed error: its index in the caller's shape
        raise exc._located(shape) from None
    return Evaluation(Rows(_INDEX[params.formulation, excitation is not None], outs, shape), shape)


def derivatives(
    params: Any,
    excitation: Any,
    activation: Any,
    fiber_length: Any,
    mtu_length: Any,
    mtu_speed: Any = 0.0,
    *,
    threads: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The state derivatives ``(activation_rate, fiber_velocity)`` (1/s, m/s).

    The function an integrator calls; same inputs and checks as ``evaluate``.
    """
    params = as_params(params)
    states = _states(excitation=excitation, activation=activation, fiber_length=fiber_length, mtu_length=mtu_length, mtu_speed=mtu_speed)
    shape = broadcast_shape(states, params)
    n = math.prod(shape)
    if n == 0:
        return np.empty(shape), np.empty(shape)
    check_result_size(2 * n, f"derivatives ({n} states)")
    cols = {k: column(v, shape) for k, v in states.items()}
    try:
        da, dl = _core.derivatives(
            params.formulation,
            param_columns(params, shape),
            cols["excitation"],
            cols["activation"],
            cols["fiber_length"],
            cols["mtu_length"],
            cols["mtu_speed"],
            n,
            check_threads(threads),
        )
    except ThelenError as exc:  # the core's typed error: its index in the caller's shape
        raise exc._located(shape) from None
    return da.reshape(shape), dl.reshape(shape)
