"""Muscle-tendon lengths and lengthening speeds from joint kinematics, through OpenSim's own path geometry.

:func:`mtu_lengths` takes an OpenSim model (``.osim``) and a motion (an
inverse-kinematics ``.mot``, or a states ``.sto``) and returns, for every
muscle and every row of the motion, the muscle-tendon length and
lengthening speed that OpenSim itself computes: the model is loaded by
OpenSim 4.6 (the ``opensim`` package, the ``opensim`` extra:
``pip install 'thelen[opensim]'``), and at each row the coordinates and
their speeds are set in a ``State``, the state is realized to velocity, and
``Muscle.getLength`` and ``Muscle.getLengtheningSpeed`` are read, so via
points, moving points, conditional points and wrapping surfaces are exactly
OpenSim's. These are the lengths OpenSim's MuscleAnalysis reports for the
same coordinates, and what ``thelen simulate --mtu-length ... --mtu-speed
...`` takes.

Decisions:

* Coordinates are matched by name: ``NAME`` (inverse kinematics ``.mot``,
  2.x states), or the coordinate's path with ``/value`` (4.x states,
  ``/jointset/hip_r/hip_flexion_r/value``). Every coordinate of the model
  must be in the motion, except a locked one, which keeps its default value
  (said in :attr:`MtuLengths.notes`); a missing one is a
  :class:`~thelen.errors.FileFormatError` naming it (a motion for another
  model). Columns that are not coordinates of the model are ignored.
* Units: with ``inDegrees=yes`` in the header the values (and speeds) of
  the rotational coordinates are converted from degrees to radians, as
  OpenSim does (translational and coupled coordinates are taken as they
  are). A header without ``inDegrees`` is read as radians, unless a
  rotational coordinate exceeds 2 pi in magnitude, which is then an error
  (most likely degrees: add ``inDegrees=yes``).
* Speeds (``speed_method``): ``"motion"`` takes the coordinates' speeds
  from the motion itself (4.x states ``.../speed``, 2.x ``NAME_u``);
  ``"spline"`` differentiates each coordinate in time as the derivative of
  the natural cubic spline through it (the interpolation ``thelen
  simulate`` uses for lengths); ``"central"`` uses second-order finite
  differences for uneven spacing instead (the three-point formula inside,
  one-sided second-order at the two ends: ``numpy.gradient`` with
  ``edge_order=2``; local: a kink or a noisy sample does not spread, but it
  is less accurate on smooth motions). ``"auto"`` (the default) is
  ``"motion"`` when the motion holds a speed for every coordinate it needs,
  else ``"spline"``. No smoothing is applied (OpenSim's AnalyzeTool fits GCV
  smoothing splines instead, optionally low-pass filtered): filter noisy
  kinematics first. Measured against OpenSim 4.6 on the coordinates' own
  speeds (CMC trials): leg6dof9musc from its ``.mot`` (degrees, 8 decimals):
  lengths within 5.2e-10 m; speeds with ``"spline"`` within 1.1e-3 m/s (RMS
  3.0e-5), with ``"central"`` 3.0e-3 m/s (RMS 2.1e-4); gait2354 (54 muscles):
  ``"spline"`` 4.0e-4 m/s (RMS 5.0e-6), ``"central"`` 2.0e-4 m/s (RMS
  9.7e-6); ``"motion"``: 5e-11 m/s (the files' 10 digits).
* Times must strictly increase, values must be finite: else a
  FileFormatError naming the file, column and row.
* OpenSim's log is turned off during the call (loading a model prints
  messages and writes ``opensim.log``); afterwards its level is restored,
  or set to Warn if it was lower (restoring Info would itself log a line).
"""

from __future__ import annotations

import math
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..errors import FileFormatError, UnknownMuscleError
from .sto import StoTable, read_sto, write_sto

__all__ = ["mtu_lengths", "MtuLengths", "SPEED_METHODS"]

#: The choices of ``speed_method``.
SPEED_METHODS = ("auto", "motion", "spline", "central")

_ROTATIONAL, _TRANSLATIONAL, _COUPLED = 1, 2, 3  # OpenSim::Coordinate::MotionType


def _opensim():
    try:
        import opensim
    except ImportError as exc:
        raise ImportError("thelen.io.mtu_lengths needs OpenSim's Python package: pip install 'thelen[opensim]' "
                          "(or pip install opensim==4.6)") from exc
    return opensim


@dataclass
class MtuLengths:
    """Muscle-tendon lengths (m) and lengthening speeds (m/s), (N, T), of ``names`` at times ``t``;
    ``speed_source`` says how the speeds were obtained, ``notes`` what was assumed; ``model`` and
    ``motion`` are the files read, ``opensim_version`` the OpenSim that computed them."""

    t: np.ndarray
    names: list[str]
    mtu_length: np.ndarray
    mtu_speed: np.ndarray
    speed_source: str
    model: str
    motion: str
    opensim_version: str
    notes: list[str] = field(default_factory=list)

    def _metadata(self) -> dict[str, str]:
        from .sto import header_text

        meta = {"model": self.model, "motion": self.motion, "computed_by": f"thelen.io.mtu_lengths with OpenSim "
                f"{self.opensim_version} (Muscle.getLength and getLengtheningSpeed)", "speeds": self.speed_source}
        return {k: header_text(v) for k, v in meta.items()}

    def length_table(self) -> StoTable:
        """The lengths as a table with a column per muscle (bare names, as MuscleAnalysis's ``_Length.sto``)."""
        return StoTable.from_columns(self.t, dict(zip(self.names, self.mtu_length)), name="MuscleTendonLength",
                                     metadata=self._metadata())

    def speed_table(self) -> StoTable:
        """The lengthening speeds, as :meth:`length_table` (MuscleAnalysis's ``_LengtheningSpeed.sto``)."""
        return StoTable.from_columns(self.t, dict(zip(self.names, self.mtu_speed)), name="MuscleTendonLengtheningSpeed",
                                     metadata=self._metadata())

    def write(self, lengths: str | os.PathLike, speeds: str | os.PathLike | None = None) -> list[Path]:
        """Write the lengths (and the speeds) as Storage ``.sto`` files: both complete or neither
        (each written to a temporary file next to it first, then moved into place)."""
        jobs = [(Path(lengths), self.length_table())] + ([(Path(speeds), self.speed_table())] if speeds is not None else [])
        if len(jobs) == 2 and jobs[0][0].absolute() == jobs[1][0].absolute():
            raise ValueError(f"MtuLengths.write: the lengths and the speeds would both be written to {jobs[0][0]}")
        tmps: list[Path] = []
        try:
            for target, table in jobs:
                tmp = target.parent / f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
                tmps.append(tmp)
                write_sto(tmp, table, name=table.name)
            for (target, _), tmp in zip(jobs, tmps):
                os.replace(tmp, target)
        finally:
            for tmp in tmps:
                tmp.unlink(missing_ok=True)
        return [target for target, _ in jobs]

    def __repr__(self) -> str:
        return (f"MtuLengths({len(self.names)} muscle(s), {self.t.size} times in [{self.t[0]:g}, {self.t[-1]:g}] s, "
                f"speeds: {self.speed_source})")


def _motion_table(motion: Any) -> StoTable:
    if isinstance(motion, StoTable):
        table = motion
    elif isinstance(motion, (str, os.PathLike)):
        table = read_sto(motion)  # FileFormatError for a malformed file, a time that does not increase...
    else:
        raise TypeError(f"mtu_lengths: motion must be a .mot/.sto path or a StoTable, got {type(motion).__name__}")
    where = str(table.path) if table.path is not None else f"the motion table {table.name!r}"
    t = table.time
    if t.size == 0:
        raise FileFormatError(f"{where}: the motion has no rows")
    if not np.isfinite(t).all():
        k = int(np.argmax(~np.isfinite(t)))
        raise FileFormatError(f"{where}: row {k + 1}: time {float(t[k])!r} is not finite")
    with np.errstate(over="ignore"):
        steps = np.diff(t)
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0))
        raise FileFormatError(f"{where}: row {k + 2}: time {float(t[k + 1])!r} does not increase (row {k + 1} has "
                              f"{float(t[k])!r}); times must be strictly increasing")
    return table


def _load_model(osim, model: Any):
    if not isinstance(model, (str, os.PathLike)):
        if hasattr(model, "getMuscles") and hasattr(model, "initSystem"):
            return model, getattr(model, "getInputFileName", lambda: "the model")() or "the model"
        raise TypeError(f"mtu_lengths: model must be an .osim path or an opensim.Model, got {type(model).__name__}")
    p = Path(model)
    if not p.is_file():
        raise FileFormatError(f"{p}: no such file (the model)" if not p.exists() else f"{p}: is not a file (the model)")
    try:
        m = osim.Model(str(p))
    except Exception as exc:  # OpenSim's exceptions arrive as RuntimeError (SWIG); keep the first line
        first = " ".join(str(exc).split())[:300]
        raise FileFormatError(f"{p}: OpenSim cannot read the model: {first}") from None
    return m, str(p)


def mtu_lengths(
    model: Any,
    motion: Any,
    muscles: Sequence[str] | None = None,
    *,
    speed_method: str = "auto",
) -> MtuLengths:
    """Muscle-tendon lengths and lengthening speeds of ``model``'s muscles along ``motion`` (module docstring).

    ``model``: an ``.osim`` path (or an ``opensim.Model``). ``motion``: a
    ``.mot``/``.sto`` path or a :class:`StoTable` of coordinates (inverse
    kinematics output, or a states file). ``muscles``: names (default: every
    muscle of the model, of any type). ``speed_method``: ``"auto"``,
    ``"motion"``, ``"spline"`` or ``"central"``. Returns an
    :class:`MtuLengths`; :meth:`MtuLengths.write` writes the two tables.
    """
    if speed_method not in SPEED_METHODS:
        raise ValueError(f"mtu_lengths: speed_method must be one of {', '.join(SPEED_METHODS)}, got {speed_method!r}")
    table = _motion_table(motion)
    where = str(table.path) if table.path is not None else f"the motion table {table.name!r}"
    osim = _opensim()
    logger = osim.Logger
    level = logger.getLevelString()
    logger.setLevelString("off")  # OpenSim's messages (model loading, missing .vtp meshes) stay off stdout and opensim.log
    try:
        m, model_name = _load_model(osim, model)
        state = m.initSystem()
        return _compute(osim, m, model_name, state, table, where, muscles, speed_method)
    finally:
        # restoring Info (or lower) would itself log "Set log level to Info." (and create opensim.log): Warn then
        quiet = level.lower() in ("warn", "warning", "error", "critical", "off")
        logger.setLevelString(level if quiet else "warn")


def _compute(osim, m, model_name: str, state, table: StoTable, where: str, muscles, speed_method: str) -> MtuLengths:
    cs = m.getCoordinateSet()
    coords = [cs.get(i) for i in range(cs.getSize())]
    ms = m.getMuscles()
    all_muscles = {ms.get(i).getName(): ms.get(i) for i in range(ms.getSize())}
    if muscles is None:
        names = list(all_muscles)
    else:
        names = [muscles] if isinstance(muscles, str) else list(muscles)
        for n in names:
            if n not in all_muscles:
                raise UnknownMuscleError(f"{model_name}: no muscle {n!r}; its muscles: {', '.join(all_muscles) or 'none'}")
        dup = next((n for n in names if names.count(n) > 1), None)
        if dup is not None:
            raise ValueError(f"mtu_lengths: muscle {dup!r} is given twice")
    if not names:
        raise FileFormatError(f"{model_name}: the model has no muscles")

    labels = set(table.labels)
    notes: list[str] = []
    value_col: dict[str, str] = {}
    speed_col: dict[str, str] = {}
    missing: list[str] = []
    for c in coords:
        name, path = c.getName(), c.getAbsolutePathString()
        col = next((x for x in (name, f"{path}/value") if x in labels), None)
        if col is None:
            if c.getDefaultLocked():
                notes.append(f"coordinate {name} is not in the motion; it is locked, at its default value "
                             f"{c.getDefaultValue():g}")
                continue
            missing.append(name)
            continue
        value_col[name] = col
        scol = next((x for x in (f"{path}/speed", f"{name}_u") if x in labels), None)
        if scol is not None:
            speed_col[name] = scol
    if missing:
        found = len(value_col)
        shown = [x for x in table.labels[:10]]
        raise FileFormatError(
            f"{where}: no column for coordinate{'s' if len(missing) > 1 else ''} {', '.join(missing)} of the model "
            f"{model_name}" + (" (none of its coordinates is in the motion: a motion for another model?)" if not found else "")
            + f"; the motion's columns: {', '.join(shown)}{', ...' if len(table.labels) > 10 else ''}"
        )
    used = [c for c in coords if c.getName() in value_col]

    has_inDegrees = any(k.lower() == "indegrees" for k in table.metadata)
    q: dict[str, np.ndarray] = {}
    for c in used:
        name = c.getName()
        v = table.column(value_col[name]).astype(float)
        bad = ~np.isfinite(v)
        if bad.any():
            k = int(np.argmax(bad))
            raise FileFormatError(f"{where}: column {value_col[name]!r}, row {k + 1} (t = {table.time[k]:g} s): "
                                  f"{float(v[k])!r} is not a finite coordinate value")
        q[name] = v
    rotational = [c.getName() for c in used if c.getMotionType() == _ROTATIONAL]
    if table.in_degrees:
        scale = math.pi / 180.0
        notes.append("inDegrees=yes: rotational coordinates converted from degrees to radians")
    else:
        scale = 1.0
        if not has_inDegrees:
            big = [n for n in rotational if np.abs(q[n]).max() > 2 * math.pi]
            if big:
                raise FileFormatError(
                    f"{where}: the header has no inDegrees line and rotational coordinate {big[0]} reaches "
                    f"{float(np.abs(q[big[0]]).max()):g}, more than 2 pi: are the angles in degrees? add inDegrees=yes "
                    "(or inDegrees=no) to the header")
            notes.append("no inDegrees line in the header: coordinates read as radians")
    for n in rotational:
        q[n] = q[n] * scale

    t = table.time.astype(float)
    method = speed_method
    if method == "auto":
        method = "motion" if all(c.getName() in speed_col for c in used) else "spline"
    u: dict[str, np.ndarray] = {}
    if method == "motion":
        lacking = [c.getName() for c in used if c.getName() not in speed_col]
        if lacking:
            raise FileFormatError(f"{where}: speed_method 'motion': no speed column for coordinate"
                                  f"{'s' if len(lacking) > 1 else ''} {', '.join(lacking)} (tried '.../speed' and 'NAME_u')")
        for c in used:
            name = c.getName()
            v = table.column(speed_col[name]).astype(float)
            bad = ~np.isfinite(v)
            if bad.any():
                k = int(np.argmax(bad))
                raise FileFormatError(f"{where}: column {speed_col[name]!r}, row {k + 1} (t = {t[k]:g} s): "
                                      f"{float(v[k])!r} is not a finite speed")
            u[name] = v * (scale if name in rotational else 1.0)
        source = f"the coordinates' speeds in {where}"
    else:
        if t.size < 2:
            raise FileFormatError(f"{where}: one row only: speeds need at least 2 rows to differentiate "
                                  "(or speed columns in the motion)")
        for c in used:
            name = c.getName()
            if method == "central":
                u[name] = np.gradient(q[name], t, edge_order=2 if t.size >= 3 else 1)
            else:
                from ..signal import Signal

                try:
                    u[name] = np.asarray(Signal.cubic(t, q[name]).derivative(t), float)
                except ValueError as exc:
                    raise FileFormatError(f"{where}: column {value_col[name]!r}: {exc}") from None
        source = ("the coordinates differentiated in time: second-order finite differences for uneven spacing "
                  "(numpy.gradient, edge_order=2)" if method == "central" else
                  "the coordinates differentiated in time: the derivative of a natural cubic spline through each")

    sel = [all_muscles[n] for n in names]
    lengths = np.empty((len(sel), t.size))
    speeds = np.empty((len(sel), t.size))
    cols = [(c, q[c.getName()], u[c.getName()]) for c in used]
    for j in range(t.size):
        state.setTime(float(t[j]))
        for c, qv, uv in cols:
            c.setValue(state, float(qv[j]), False)
            c.setSpeedValue(state, float(uv[j]))
        m.realizeVelocity(state)
        for i, mus in enumerate(sel):
            lengths[i, j] = mus.getLength(state)
            speeds[i, j] = mus.getLengtheningSpeed(state)
    bad = ~(np.isfinite(lengths) & np.isfinite(speeds))
    if bad.any():
        i, j = (int(x) for x in np.argwhere(bad)[0])
        raise FileFormatError(f"{where}: OpenSim gives a non-finite length or speed for muscle {names[i]!r} at "
                              f"t = {t[j]:g} s (row {j + 1}): check the coordinates there")
    version = getattr(osim, "__version__", "unknown")
    return MtuLengths(t, names, lengths, speeds, source, model_name, where, str(version), notes)
