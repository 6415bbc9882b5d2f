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
  are). A header saying ``inDegrees=no``, or without ``inDegrees``, is
  read as radians, unless a rotational coordinate holds a value that
  cannot be radians: more than 2 pi in magnitude, or more than 1 rad
  (57 degrees) outside the coordinate's range in the model. That is a
  FileFormatError naming the file, the column and the fix, never a silent
  conversion: CMC's ``*_Kinematics_q.sto`` of some OpenSim versions say
  ``inDegrees=no`` and hold degrees. ``in_degrees=True``/``False``
  (``--in-degrees yes|no``) overrides the header, of the motion and of the
  ``speeds`` file alike, without that check (a crank may turn past 2 pi);
  ``notes`` says so.
* ``speeds`` (``--speeds``): a table of the coordinates' speeds at the
  motion's rows, as CMC writes them (``*_Kinematics_u.sto``: a column per
  coordinate, by name; or a states file: ``.../speed``, 2.x ``NAME_u``),
  used instead of any differentiation. Every motion time must be a row of
  it (within 1e-8 s; its other rows are ignored), every coordinate taken
  from the motion needs its column, values must be finite. Its rotational
  speeds follow its own ``inDegrees`` (or ``in_degrees``); speeds that are
  about 57 times (or 1/57 of) the coordinates' own rate of change, a
  degrees/radians mix-up, are a FileFormatError naming the column.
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
  else ``"spline"``; with ``speeds`` the speeds are the file's (the
  method must then be ``"auto"``). No smoothing is applied (OpenSim's AnalyzeTool fits GCV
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
from .align import TIME_TOL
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


def _motion_table(motion: Any, what: str = "motion") -> StoTable:
    if isinstance(motion, StoTable):
        table = motion
    elif isinstance(motion, (str, os.PathLike)):
        table = read_sto(motion)  # FileFormatError for a malformed file, a time that does not increase...
    else:
        raise TypeError(f"mtu_lengths: {what} must be a .mot/.sto path or a StoTable, got {type(motion).__name__}")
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
    in_degrees: bool | None = None,
    speeds: Any = None,
) -> MtuLengths:
    """Muscle-tendon lengths and lengthening speeds of ``model``'s muscles along ``motion`` (module docstring).

    ``model``: an ``.osim`` path (or an ``opensim.Model``). ``motion``: a
    ``.mot``/``.sto`` path or a :class:`StoTable` of coordinates (inverse
    kinematics output, or a states file). ``muscles``: names (default: every
    muscle of the model, of any type). ``speed_method``: ``"auto"``,
    ``"motion"``, ``"spline"`` or ``"central"``. ``in_degrees``: True or
    False overrides the files' ``inDegrees`` (None: the headers, checked).
    ``speeds``: a ``.sto`` path or :class:`StoTable` of the coordinates'
    speeds at the motion's rows (CMC's ``*_Kinematics_u.sto``, a states
    file). Returns an :class:`MtuLengths`; :meth:`MtuLengths.write` writes
    the two tables.
    """
    if speed_method not in SPEED_METHODS:
        raise ValueError(f"mtu_lengths: speed_method must be one of {', '.join(SPEED_METHODS)}, got {speed_method!r}")
    if in_degrees is not None and not isinstance(in_degrees, (bool, np.bool_)):
        raise TypeError(f"mtu_lengths: in_degrees must be True, False or None, got {in_degrees!r}")
    if speeds is not None and speed_method != "auto":
        raise ValueError(f"mtu_lengths: speeds= gives the coordinates' speeds; speed_method={speed_method!r} "
                         "would give others (leave it 'auto')")
    table = _motion_table(motion)
    where = str(table.path) if table.path is not None else f"the motion table {table.name!r}"
    units = None if in_degrees is None else bool(in_degrees)
    speed_table = None if speeds is None else _motion_table(speeds, "speeds")
    osim = _opensim()
    logger = osim.Logger
    level = logger.getLevelString()
    logger.setLevelString("off")  # OpenSim's messages (model loading, missing .vtp meshes) stay off stdout and opensim.log
    try:
        m, model_name = _load_model(osim, model)
        state = m.initSystem()
        return _compute(osim, m, model_name, state, table, where, muscles, speed_method, units, speed_table)
    finally:
        # restoring Info (or lower) would itself log "Set log level to Info." (and create opensim.log): Warn then
        quiet = level.lower() in ("warn", "warning", "error", "critical", "off")
        logger.setLevelString(level if quiet else "warn")


def _compute(osim, m, model_name: str, state, table: StoTable, where: str, muscles, speed_method: str,
             units: bool | None, speed_table: StoTable | None) -> MtuLengths:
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

    q: dict[str, np.ndarray] = {}
    for c in used:
        name = c.getName()
        q[name] = _finite(table, where, value_col[name], "coordinate value")
    rotational = [c for c in used if c.getMotionType() == _ROTATIONAL]
    scale = _units(table, where, "motion", units, [(c, value_col[c.getName()], q[c.getName()]) for c in rotational], notes)
    for c in rotational:
        q[c.getName()] = q[c.getName()] * scale

    t = table.time.astype(float)
    method = speed_method
    if speed_table is not None:
        method = "file"
    elif method == "auto":
        method = "motion" if all(c.getName() in speed_col for c in used) else "spline"
    u: dict[str, np.ndarray] = {}
    if method == "file":
        assert speed_table is not None
        u, source = _file_speeds(speed_table, where, used, rotational, q, t, units, notes)
    elif method == "motion":
        lacking = [c.getName() for c in used if c.getName() not in speed_col]
        if lacking:
            raise FileFormatError(f"{where}: speed_method 'motion': no speed column for coordinate"
                                  f"{'s' if len(lacking) > 1 else ''} {', '.join(lacking)} (tried '.../speed' and 'NAME_u')")
        rot = {c.getName() for c in rotational}
        for c in used:
            name = c.getName()
            u[name] = _finite(table, where, speed_col[name], "speed") * (scale if name in rot else 1.0)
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


# -- units and speeds files ------------------------------------------------------------------------------------
#: How far outside a rotational coordinate's range (rad) a value may be and still be read as radians.
RANGE_MARGIN = 1.0
_DEG = math.pi / 180.0


def _finite(table: StoTable, where: str, col: str, what: str) -> np.ndarray:
    v = table.column(col).astype(float)
    bad = ~np.isfinite(v)
    if bad.any():
        k = int(np.argmax(bad))
        raise FileFormatError(f"{where}: column {col!r}, row {k + 1} (t = {table.time[k]:g} s): {float(v[k])!r} is not a "
                              f"finite {what}")
    return v


def _not_radians(c, v: np.ndarray) -> tuple[float, str] | None:
    """(the value, why) if the values ``v`` of rotational coordinate ``c`` cannot be radians, else None."""
    peak = float(v[int(np.argmax(np.abs(v)))])
    lo, hi = float(c.getRangeMin()), float(c.getRangeMax())
    ranged = math.isfinite(lo) and math.isfinite(hi) and lo <= hi
    rng = f"[{lo:.4g}, {hi:.4g}] rad" if ranged else ""
    if abs(peak) > 2 * math.pi:
        return peak, "more than 2 pi" + (f" (its range in the model: {rng})" if rng else "")
    if ranged:
        out = np.maximum(lo - v, v - hi)
        k = int(np.argmax(out))
        if out[k] > RANGE_MARGIN:
            return float(v[k]), f"more than {RANGE_MARGIN:g} rad outside its range in the model, {rng}"
    return None


def _units(table: StoTable, where: str, what: str, units: bool | None, cols: list, notes: list[str]) -> float:
    """The factor to radians of the rotational values of ``table`` (``cols``: (coordinate, column, values))."""
    has_line = any(k.lower() == "indegrees" for k in table.metadata)
    said = "inDegrees=yes" if table.in_degrees else ("inDegrees=no" if has_line else "no inDegrees line")
    if units is not None:
        how = "degrees, converted to radians" if units else "radians"
        if has_line and units == table.in_degrees:
            notes.append(f"{what}: in_degrees={units}: rotational values read as {how}, as its header says")
        else:
            notes.append(f"{what}: in_degrees={units} overrides its header ({said}): rotational values read as {how}")
        return _DEG if units else 1.0
    if table.in_degrees:
        notes.append(f"{what}: inDegrees=yes: rotational values converted from degrees to radians")
        return _DEG
    bad = [(c, col, *why) for c, col, v in cols if (why := _not_radians(c, v)) is not None]
    if bad:
        c, col, value, reason = max(bad, key=lambda b: abs(b[2]))
        head = "the header says inDegrees=no (radians), but" if has_line else "the header has no inDegrees line and"
        raise FileFormatError(
            f"{where}: {head} rotational coordinate {c.getName()} (column {col!r}) reaches {value:g}, {reason}, which "
            "cannot be radians: are the angles in degrees? (CMC's *_Kinematics_q.sto of some OpenSim versions say "
            "inDegrees=no and hold degrees.) Read them as degrees with --in-degrees yes (Python: in_degrees=True), or "
            "as radians anyway with --in-degrees no (in_degrees=False), or correct the header's inDegrees line")
    notes.append(f"{what}: {said if has_line else 'no inDegrees line in the header'}: rotational values read as radians")
    return 1.0


def _file_speeds(st: StoTable, where: str, used: list, rotational: list, q: dict[str, np.ndarray], t: np.ndarray,
                 units: bool | None, notes: list[str]) -> tuple[dict[str, np.ndarray], str]:
    """The coordinates' speeds from a speeds table (CMC's *_Kinematics_u.sto, a states file) at the motion's rows."""
    swhere = str(st.path) if st.path is not None else f"the speeds table {st.name!r}"
    ts = st.time.astype(float)
    right = np.clip(np.searchsorted(ts, t), 0, ts.size - 1)
    left = np.clip(right - 1, 0, ts.size - 1)
    near = np.where(np.abs(ts[left] - t) <= np.abs(ts[right] - t), left, right)
    miss = np.abs(ts[near] - t) > TIME_TOL
    if miss.any():
        k = int(np.argmax(miss))
        raise FileFormatError(
            f"{swhere}: no row at t = {float(t[k])!r} s (row {k + 1} of the motion {where}): the speeds must be at the "
            f"motion's times (within {TIME_TOL:g} s), as CMC's *_Kinematics_u.sto is beside its *_Kinematics_q.sto")
    labels = set(st.labels)
    cols: dict[str, str] = {}
    for c in used:
        name, path = c.getName(), c.getAbsolutePathString()
        col = next((x for x in (f"{path}/speed", f"{name}_u", name) if x in labels), None)
        if col is not None:
            cols[name] = col
    lacking = [c.getName() for c in used if c.getName() not in cols]
    if lacking:
        raise FileFormatError(f"{swhere}: no speed column for coordinate{'s' if len(lacking) > 1 else ''} "
                              f"{', '.join(lacking)} (tried '.../speed', 'NAME_u' and 'NAME')")
    u = {name: _finite(st, swhere, col, "speed")[near] for name, col in cols.items()}
    scale = _units(st, swhere, "speeds", units, [], notes)
    for c in rotational:
        u[c.getName()] = u[c.getName()] * scale
    if t.size >= 3:
        for c in rotational:
            name = c.getName()
            rate = np.gradient(q[name], t, edge_order=2)
            energy = float(np.dot(rate, rate))
            if not (energy > 0.0 and math.isfinite(energy)):
                continue
            ratio = float(np.dot(u[name], rate)) / energy
            for factor, read, held in ((1 / _DEG, "radians", "degrees"), (_DEG, "degrees", "radians")):
                if factor / 2.5 < ratio < factor * 2.5:
                    raise FileFormatError(
                        f"{swhere}: column {cols[name]!r}: the speeds of rotational coordinate {name}, read as {read}, are "
                        f"{ratio:.3g} times its rate of change in the motion: they are most likely in {held} per second. "
                        f"Correct the speeds file's inDegrees line, or give --in-degrees (Python: in_degrees=) for both files")
    return u, f"the coordinates' speeds in {swhere} (at the motion's rows)"
