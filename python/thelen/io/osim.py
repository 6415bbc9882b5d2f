"""Read Thelen 2003 muscle parameters from an OpenSim model file (``.osim``).

``read_osim(path)`` returns an :class:`OsimModel`: every ``Thelen2003Muscle``
and ``Thelen2003Muscle_Deprecated`` element found at any depth under the
model's ``<ForceSet>`` (matched by tag name, never by position), as
:class:`~thelen.params.MuscleParams`, in file order. Other forces are listed
in ``skipped``, properties that the model does not use in ``unused``, and
values that were not in the file in ``assumed``.

Value resolution, for each parameter of each muscle:

1. the muscle's own element text (surrounding whitespace is ignored);
2. else the object of the same tag in a ``<defaults>`` block (the
   ForceSet's own ``<defaults>`` if it has one, else ``<Model><defaults>``),
   e.g. ``<Thelen2003Muscle name="default">``; such values are listed in
   ``inherited``;
3. else the default of the OpenSim version that wrote the file (from
   ``<OpenSimDocument Version=...>``: ``<= 20302`` is 2.x, ``20303..39999``
   is 3.x, ``>= 40000`` is 4.x); such values are listed in ``assumed``.

Which parameters and defaults apply depends on the element:

* ``Thelen2003Muscle`` in a 2.x file, and ``Thelen2003Muscle_Deprecated``
  in any file, are the model this package implements. Their properties
  map one to one onto the MuscleParams fields (``Vmax`` is ``vmax`` ...;
  2.x's old name ``pennation_angle`` is accepted for
  ``pennation_angle_at_optimal``), and their defaults are the seed's
  constants, ``thelen.params.DEFAULTS`` (0.01/0.04 s, Vmax 10, Vmax0 5,
  FmaxTendonStrain 0.033, FmaxMuscleStrain 0.6, KshapeActive 0.5,
  KshapePassive 4, damping 0.05, Af 0.3, Flen 1.8). ``max_contraction_velocity``
  is not used by this formulation and is listed in ``unused``.
* ``Thelen2003Muscle`` in a 3.x or 4.x file is OpenSim's newer class, with
  newer defaults (0.015/0.050 s, FmaxTendonStrain 0.04, FmaxMuscleStrain
  0.6, KshapeActive 0.45, KshapePassive 5.0, Af 0.25, Flen 1.4) and no
  ``Vmax``/``Vmax0``/``damping`` (OpenSim 3.x/4.x ignores them; if present
  they are listed in ``unused``). **Decision:** such a muscle is mapped
  onto the 2.x model with ``vmax`` = ``max_contraction_velocity`` (default
  10), ``vmax0 = vmax / 2`` (the seed's ratio 5/10) and ``damping = 0.05``
  (the seed's value). ``vmax0`` and ``damping`` are always recorded in
  ``assumed`` for these muscles, because the file cannot give them. The
  newer class's other dynamics (activation-dependent time constants,
  ``minimum_activation``, ``maximum_pennation_angle``,
  ``fv_linear_extrap_threshold``) have no counterpart here; those
  properties, when present, are listed in ``unused``.

The four per-muscle parameters default to 1000 N, 0.1 m, 0.2 m and 0 rad in
every version (the OpenSim constructor's values).

``unused`` holds, per muscle, every simple (text-only) property that
applies to the muscle (its own, or inherited from the ``<defaults>`` block)
and that did not become a MuscleParams field: ``appliesForce`` /
``isDisabled``, ``min_control``, ``max_control``, ``optimal_force``,
``default_activation``, ``default_fiber_length``, ``ignore_*`` and so on,
as the stripped text of the element. The path (``GeometryPath``) is not
read.

All problems raise :class:`~thelen.errors.FileFormatError` with the file
name: a missing file, malformed XML, no ``<Model>`` or ``<ForceSet>``, a
muscle without a name, duplicate muscle names, a non-numeric or invalid
value (naming the muscle and the property).
"""

from __future__ import annotations

import difflib
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Iterable, Iterator

from ..errors import FileFormatError, UnknownMuscleError
from ..params import DEFAULTS, FIELDS, MuscleParams
from ._xml import leaf_text, parse_document, parse_float

__all__ = ["OsimModel", "read_osim", "opensim_era", "THELEN_TAGS", "NEW_DEFAULTS"]

#: The element tags read as Thelen 2003 muscles.
THELEN_TAGS: tuple[str, ...] = ("Thelen2003Muscle", "Thelen2003Muscle_Deprecated")

# field -> OpenSim property names, preferred first (2.x / _Deprecated formulation).
_OLD_XML: dict[str, tuple[str, ...]] = {
    "max_isometric_force": ("max_isometric_force",),
    "optimal_fiber_length": ("optimal_fiber_length",),
    "tendon_slack_length": ("tendon_slack_length",),
    "pennation_angle_at_optimal": ("pennation_angle_at_optimal", "pennation_angle"),
    "activation_time_constant": ("activation_time_constant",),
    "deactivation_time_constant": ("deactivation_time_constant",),
    "vmax": ("Vmax",),
    "vmax0": ("Vmax0",),
    "fmax_tendon_strain": ("FmaxTendonStrain",),
    "fmax_muscle_strain": ("FmaxMuscleStrain",),
    "kshape_active": ("KshapeActive",),
    "kshape_passive": ("KshapePassive",),
    "damping": ("damping",),
    "af": ("Af",),
    "flen": ("Flen",),
}

# The 3.x/4.x Thelen2003Muscle: no Vmax/Vmax0/damping; vmax is max_contraction_velocity.
_NEW_XML: dict[str, tuple[str, ...]] = {
    **{k: v for k, v in _OLD_XML.items() if k not in ("vmax", "vmax0", "damping")},
    "pennation_angle_at_optimal": ("pennation_angle_at_optimal",),
    "vmax": ("max_contraction_velocity",),
}

#: Defaults of the 3.x/4.x ``Thelen2003Muscle`` (``constructProperties`` at
#: v3.2.0 and 4.6), for the fields it has; ``vmax0`` and ``damping`` are the
#: package's choice (see the module docstring).
NEW_DEFAULTS: dict[str, float] = {
    "max_isometric_force": 1000.0,
    "optimal_fiber_length": 0.1,
    "tendon_slack_length": 0.2,
    "pennation_angle_at_optimal": 0.0,
    "activation_time_constant": 0.015,
    "deactivation_time_constant": 0.050,
    "vmax": 10.0,  # max_contraction_velocity
    "fmax_tendon_strain": 0.04,
    "fmax_muscle_strain": 0.6,
    "kshape_active": 0.45,
    "kshape_passive": 5.0,
    "af": 0.25,
    "flen": 1.4,
}
_NEW_DAMPING = DEFAULTS["damping"]  # the seed's 0.05
_VMAX0_RATIO = DEFAULTS["vmax0"] / DEFAULTS["vmax"]  # the seed's 5/10

_OTHER_MUSCLE = re.compile(r"Muscle(_Deprecated)?$")


def opensim_era(version: int) -> str:
    """The OpenSim major version ("2.x", "3.x", "4.x") that writes a document Version.

    20302 is OpenSim 2.4; 20303 was written by the 3.0 betas and by many files
    shipped with 3.x, so it counts as 3.x; 30000-39999 is 3.x; >= 40000 is 4.x.
    """
    if version <= 20302:
        return "2.x"
    if version < 40000:
        return "3.x"
    return "4.x"


class OsimModel:
    """The Thelen 2003 muscles of an OpenSim model file, as read by :func:`read_osim`.

    Attributes
    ----------
    path : Path
        The file read.
    name : str
        The ``<Model name=...>`` attribute.
    version : int
        The ``<OpenSimDocument Version=...>`` attribute.
    opensim_version : str
        "2.x", "3.x" or "4.x" (see :func:`opensim_era`).
    muscles : dict[str, MuscleParams]
        Muscle name -> parameters, in file order.
    muscle_types : dict[str, str]
        Muscle name -> element tag (``Thelen2003Muscle`` or ``..._Deprecated``).
    skipped : list[tuple[str, str]]
        ``(name, type)`` of the other forces and muscles in the ForceSet.
    unused : dict[str, dict[str, str]]
        Muscle name -> {XML property: text} of properties not used by the model.
    assumed : dict[str, dict[str, float]]
        Muscle name -> {field: value} of fields given neither by the muscle nor
        by a ``<defaults>`` block (the version's default, or a derived value).
    inherited : dict[str, dict[str, float]]
        Muscle name -> {field: value} of fields taken from the ``<defaults>`` block.
    """

    def __init__(
        self,
        path: Path,
        name: str,
        version: int,
        muscles: dict[str, MuscleParams],
        muscle_types: dict[str, str],
        skipped: list[tuple[str, str]],
        unused: dict[str, dict[str, str]],
        assumed: dict[str, dict[str, float]],
        inherited: dict[str, dict[str, float]],
    ) -> None:
        self.path = Path(path)
        self.name = name
        self.version = int(version)
        self.opensim_version = opensim_era(self.version)
        self.muscles = muscles
        self.muscle_types = muscle_types
        self.skipped = skipped
        self.unused = unused
        self.assumed = assumed
        self.inherited = inherited

    @property
    def names(self) -> list[str]:
        """Muscle names, in file order."""
        return list(self.muscles)

    def __len__(self) -> int:
        return len(self.muscles)

    def __iter__(self) -> Iterator[str]:
        return iter(self.muscles)

    def __contains__(self, name: object) -> bool:
        return name in self.muscles

    def __getitem__(self, name: str) -> MuscleParams:
        """The parameters of one muscle; UnknownMuscleError if the model lacks it."""
        try:
            return self.muscles[name]
        except (KeyError, TypeError):
            raise self._unknown(name) from None

    def params(self, names: Iterable[str] | str | None = None) -> MuscleParams:
        """The muscles ``names`` (default: all, in file order) stacked: fields of shape (N,).

        A single name (a str) gives shape (1,). Unknown names raise
        UnknownMuscleError listing close matches and the available names.
        """
        if names is None:
            names = self.names
        elif isinstance(names, str):
            names = [names]
        else:
            names = list(names)
        if not names:
            if not self.muscles:
                raise FileFormatError(f"{self.path}: the model has no Thelen2003Muscle")
            raise ValueError("params(): empty list of muscle names")
        return MuscleParams.stack([self[n] for n in names])

    def _unknown(self, name: object) -> UnknownMuscleError:
        text = f"{name!r} is not a Thelen 2003 muscle of model {self.name!r} ({self.path})"
        other = dict(self.skipped).get(name) if isinstance(name, str) else None
        if other is not None:
            text += f"; it is a {other}, which this package does not read"
        close = difflib.get_close_matches(str(name), self.names, n=3, cutoff=0.6)
        if close:
            text += f"; did you mean {', '.join(repr(c) for c in close)}?"
        if self.muscles:
            text += f" Available ({len(self.muscles)}): {', '.join(self.names)}"
        else:
            text += " The model has no Thelen 2003 muscles."
        return UnknownMuscleError(text)

    def __repr__(self) -> str:
        shown = ", ".join(self.names[:6]) + (", ..." if len(self.muscles) > 6 else "")
        n_assumed = sum(1 for a in self.assumed.values() if a)
        return (
            f"OsimModel(name={self.name!r}, path={str(self.path)!r}, version={self.version} "
            f"({self.opensim_version}), {len(self.muscles)} muscles [{shown}], "
            f"{len(self.skipped)} skipped, {n_assumed} with assumed values)"
        )


def _leaf_props(element: ET.Element, where: str) -> dict[str, str]:
    """The text-only children of an element: {tag: stripped text}."""
    props: dict[str, str] = {}
    for child in element:
        if len(child):
            continue
        if child.tag in props:
            raise FileFormatError(f"{where}: property <{child.tag}> appears twice")
        props[child.tag] = leaf_text(child)
    return props


def _walk(element: ET.Element) -> Iterator[tuple[ET.Element, ET.Element]]:
    """(parent, child) pairs under element, in document order, without entering
    ``<defaults>`` blocks or the Thelen muscles themselves."""
    for child in element:
        yield element, child
        if child.tag != "defaults" and child.tag not in THELEN_TAGS:
            yield from _walk(child)


def _default_objects(*holders: ET.Element | None) -> dict[str, ET.Element]:
    """tag -> default object, from the ``<defaults>`` blocks of the holders (later wins)."""
    found: dict[str, ET.Element] = {}
    for holder in holders:
        if holder is None:
            continue
        for block in holder.findall("defaults"):
            for obj in block:
                found[obj.tag] = obj
    return found


def _resolve(
    path: Path, version: int, tag: str, name: str, element: ET.Element, default: ET.Element | None
) -> tuple[MuscleParams, dict[str, str], dict[str, float], dict[str, float]]:
    """Parameters, unused properties, assumed and inherited fields of one muscle."""
    where = f"{path}: muscle {name!r} ({tag})"
    own = _leaf_props(element, where)
    dwhere = f"{path}: <defaults> {tag} (used by muscle {name!r})"
    dflt = _leaf_props(default, dwhere) if default is not None else {}
    old = tag == "Thelen2003Muscle_Deprecated" or opensim_era(version) == "2.x"
    table, fallback = (_OLD_XML, DEFAULTS) if old else (_NEW_XML, NEW_DEFAULTS)

    values: dict[str, float] = {}
    assumed: dict[str, float] = {}
    inherited: dict[str, float] = {}
    consumed: set[str] = set()
    for field, xml_names in table.items():
        for props, loc, store in ((own, where, None), (dflt, dwhere, inherited)):
            hit = next((n for n in xml_names if n in props), None)
            if hit is not None:
                value = parse_float(props[hit], f"{loc}: <{hit}>")
                try:
                    MuscleParams(**{field: value})
                except ValueError as exc:
                    raise FileFormatError(f"{loc}: <{hit}> = {props[hit]!r} is invalid: {exc}") from None
                values[field] = value
                consumed.add(hit)
                if store is not None:
                    store[field] = value
                break
        else:
            values[field] = assumed[field] = fallback[field]
    if not old:
        values["vmax0"] = assumed["vmax0"] = values["vmax"] * _VMAX0_RATIO
        values["damping"] = assumed["damping"] = _NEW_DAMPING
    unused = {k: v for k, v in {**dflt, **own}.items() if k not in consumed}
    params = MuscleParams(**{f: values[f] for f in FIELDS})
    order = {f: i for i, f in enumerate(FIELDS)}
    assumed = dict(sorted(assumed.items(), key=lambda kv: order[kv[0]]))
    return params, unused, assumed, inherited


def read_osim(path: str | os.PathLike) -> OsimModel:
    """Read the Thelen 2003 muscles of an OpenSim ``.osim`` model (see the module docstring)."""
    p, version, model = parse_document(path, "Model")
    forceset = model.find("ForceSet")
    if forceset is None:
        raise FileFormatError(f"{p}: the model has no <ForceSet> (no muscles to read)")
    if forceset.get("file", "").strip() and forceset.find("objects") is None:
        raise FileFormatError(
            f"{p}: the <ForceSet> refers to the external file {forceset.get('file')!r}, which read_osim does not follow"
        )
    defaults = _default_objects(model, forceset)

    muscles: dict[str, MuscleParams] = {}
    types: dict[str, str] = {}
    unused: dict[str, dict[str, str]] = {}
    assumed: dict[str, dict[str, float]] = {}
    inherited: dict[str, dict[str, float]] = {}
    skipped: list[tuple[str, str]] = []
    objects = {id(el) for el in forceset.findall("objects")}
    for parent, el in _walk(forceset):
        if el.tag in THELEN_TAGS:
            name = (el.get("name") or "").strip()
            if not name:
                raise FileFormatError(f"{p}: a <{el.tag}> in the ForceSet has no name attribute")
            if name in muscles:
                raise FileFormatError(f"{p}: two muscles are named {name!r}")
            params, unused[name], assumed[name], inherited[name] = _resolve(
                p, version, el.tag, name, el, defaults.get(el.tag)
            )
            muscles[name] = params
            types[name] = el.tag
        elif id(parent) in objects or _OTHER_MUSCLE.search(el.tag):
            skipped.append((el.get("name", ""), el.tag))
    return OsimModel(
        path=p,
        name=model.get("name", ""),
        version=version,
        muscles=muscles,
        muscle_types=types,
        skipped=skipped,
        unused=unused,
        assumed=assumed,
        inherited=inherited,
    )
