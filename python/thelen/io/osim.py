"""Read Thelen 2003 muscle parameters from an OpenSim model file (``.osim``).

``read_osim(path, formulation=None)`` returns an :class:`OsimModel`: every
``Thelen2003Muscle`` and ``Thelen2003Muscle_Deprecated`` element found at
any depth under the model's ``<ForceSet>`` (matched by tag name, never by
position), in file order, each as the parameters of its formulation
(``docs/model.md`` is the ``"opensim2"`` model, ``docs/opensim4.md`` the
``"opensim4"`` one, ``docs/opensim3.md`` ``"opensim3"`` and ``"opensim3.0"``;
``docs/trials.md`` says which file gets which), by the file's Version
(:data:`VERSIONS`, :func:`native_formulation`):

* ``Thelen2003Muscle`` in a 2.x file (Version <= 20302) and
  ``Thelen2003Muscle_Deprecated`` in any file: ``"opensim2"``, a
  :class:`~thelen.MuscleParams`;
* ``Thelen2003Muscle`` in a 3.x file (Version 20303 to 30512):
  ``"opensim3"``, a :class:`~thelen.MuscleParams3`, the model of OpenSim
  3.1-3.3 (every 3.x release writes 30000, and the OpenSim 4.0 development
  builds that wrote 30500-30512 still clamped the excitation as 3.1 did).
  Version 30000 cannot tell OpenSim 3.0 from 3.1-3.3, whose activation rules
  differ: ``formulation="opensim3.0"`` follows 3.0;
* ``Thelen2003Muscle`` in a later file (Version >= 30513, when OpenSim
  stopped clamping the excitation; 4.x writes >= 40000): ``"opensim4"``, a
  :class:`~thelen.MuscleParams4`;
* every muscle as ``formulation`` when it is given (``"opensim2"``,
  ``"opensim3"``, ``"opensim3.0"`` or ``"opensim4"``): a file's version does
  not prove which OpenSim made a result set (e.g. 2.x results kept beside a
  model file upgraded later; :func:`thelen.io.load_trial` notes where the
  versions of a trial's files disagree).

``OsimModel.formulation[name]`` says which one each muscle got and why, e.g.
``("opensim4", "Thelen2003Muscle in a Version 40000 file (OpenSim 4.x)")``.
A model with both elements gives both classes; :meth:`OsimModel.params`
refuses to stack muscles of two formulations (the error names the muscles
of each) and :meth:`OsimModel.params_by_formulation` splits them.

Other forces are listed in ``skipped``, properties that the chosen
formulation does not have in ``unused`` (nothing is dropped silently), and
values that were not in the file in ``assumed`` (with ``assumed_reason``
saying where each value comes from).

Value resolution, for each parameter of each muscle:

1. the muscle's own element text (surrounding whitespace is ignored);
2. else the object of the same tag in a ``<defaults>`` block (the
   ForceSet's own ``<defaults>`` if it has one, else ``<Model><defaults>``),
   e.g. ``<Thelen2003Muscle name="default">``; such values are listed in
   ``inherited``;
3. else a default, listed in ``assumed``: the four per-muscle parameters
   are 1000 N, 0.1 m, 0.2 m and 0 rad in every version (the OpenSim
   constructor's values); the others are the defaults of the element in
   the OpenSim version that wrote the file (``<OpenSimDocument
   Version=...>``: ``<= 20302`` is 2.x, ``20303..39999`` is 3.x,
   ``>= 40000`` is 4.x), as below.

The readings:

* **2.x ``Thelen2003Muscle`` / ``Thelen2003Muscle_Deprecated`` as
  "opensim2"** (the default for them). Properties map one to one onto the
  MuscleParams fields (``Vmax`` is ``vmax``, ``Vmax0`` ``vmax0`` ...; 2.x's
  old name ``pennation_angle`` is accepted for
  ``pennation_angle_at_optimal``); defaults are OpenSim 2.x's,
  ``thelen.params.DEFAULTS`` (0.01/0.04 s, Vmax 10, Vmax0 5,
  FmaxTendonStrain 0.033, FmaxMuscleStrain 0.6, KshapeActive 0.5,
  KshapePassive 4, damping 0.05, Af 0.3, Flen 1.8).
  ``max_contraction_velocity`` (a property of OpenSim's Muscle base class
  that the 2.x model does not use) is listed in ``unused``.
* **3.x/4.x ``Thelen2003Muscle`` as "opensim3", "opensim3.0" or
  "opensim4"** (the default for it: "opensim3" up to Version 30512, then
  "opensim4"). The three have the same fields. Properties map one to one
  onto the MuscleParams4 fields
  (``max_contraction_velocity``, ``minimum_activation``,
  ``fv_linear_extrap_threshold``, ``maximum_pennation_angle``, ...);
  ``Vmax``, ``Vmax0`` and ``damping``, which OpenSim 3.x/4.x ignores, are
  listed in ``unused`` when present. Defaults: OpenSim 4.6's,
  ``thelen.params.DEFAULTS_OPENSIM4`` (0.015/0.050 s,
  max_contraction_velocity 10, minimum_activation 0.01, FmaxTendonStrain
  0.04, FmaxMuscleStrain 0.6, KshapeActive 0.45, KshapePassive 5, Af 0.25,
  Flen 1.4, fv_linear_extrap_threshold 0.95, maximum_pennation_angle
  acos(0.1)). For 3.x files the same values are used: they are those of
  ``constructProperties`` at v3.2.0 for the properties 3.x has, and 3.x
  fixes the minimum activation at 0.01 and the maximum pennation angle at
  acos(0.1) without making them properties. Not verified: the 3.0 betas
  (files at Version 20303) may have had other defaults (development
  sources of 2012 show FmaxTendonStrain 0.033 and Flen 1.8); 4.6's are
  used for them too. 3.1-3.3 also clamped the excitation to
  [minimum_activation, 1], which 4.x (and thelen's ``"opensim4"``) does
  not (``"opensim3"`` does; ``"opensim3.0"`` is 3.0's rescaled rule); that
  matters only for excitations below the minimum activation.
* **``formulation="opensim2"`` on a 3.x/4.x ``Thelen2003Muscle``** (an
  explicit request: for results made by 2.x with a file upgraded later).
  The element is mapped onto the 2.x model: ``vmax`` =
  ``max_contraction_velocity`` (default 10), ``vmax0 = vmax / 2`` and
  ``damping = 0.05`` (OpenSim 2.x's ratio and value); both are always in
  ``assumed``, since a 3.x/4.x element cannot give them. The other fields
  take the file's values, else the element's own 3.x/4.x defaults (above).
  ``minimum_activation``, ``fv_linear_extrap_threshold``,
  ``maximum_pennation_angle``, ``Vmax``, ``Vmax0`` and ``damping``, when
  present, are listed in ``unused``.
* **``formulation="opensim4"`` (or ``"opensim3"``, ``"opensim3.0"``) on a
  2.x ``Thelen2003Muscle`` or a ``Thelen2003Muscle_Deprecated``**. ``Vmax`` becomes
  ``max_contraction_velocity`` (else the element's own
  ``max_contraction_velocity``, else 10); ``Vmax0`` and ``damping`` (which
  opensim4 does not have) and an unused ``max_contraction_velocity`` are
  listed in ``unused``. The fields the 2.x element has take its 2.x
  defaults when omitted (what the file means); ``minimum_activation``,
  ``fv_linear_extrap_threshold`` and ``maximum_pennation_angle``, which a
  2.x element does not have, take OpenSim 4.6's defaults (read from the
  element if present).

``unused`` holds, per muscle, every simple (text-only) property that
applies to the muscle (its own, or inherited from the ``<defaults>`` block)
and that did not become a field: ``appliesForce`` / ``isDisabled``,
``min_control``, ``max_control``, ``optimal_force``,
``default_activation``, ``default_fiber_length``, ``ignore_*`` and so on,
as the stripped text of the element. The path (``GeometryPath``) is not
read. A property of the model (one of the names above) that holds child
elements instead of a number is an error, never a silent default.

All problems raise :class:`~thelen.errors.FileFormatError` with the file
name: a missing file, malformed XML, no ``<OpenSimDocument>`` root (a bare
``<Model>`` root is OpenSim's format before 1.6, which OpenSim 4.6 refuses
too), no ``<Model>`` or ``<ForceSet>``, a
muscle without a name, duplicate muscle names, a non-numeric or invalid
value (naming the muscle, the property and the rule), a number that is not
ASCII decimal (``1_000``, non-ASCII digits), a parameter holding child elements.
"""

from __future__ import annotations

import difflib
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Iterable, Iterator

from ..errors import FileFormatError, UnknownMuscleError
from ..params import DEFAULTS, DEFAULTS_OPENSIM4, FORMULATIONS, BaseParams, _check_field, params_class
from ._numbers import shown
from ._xml import leaf_text, parse_document, parse_float, value_text

__all__ = ["OsimModel", "read_osim", "opensim_era", "native_formulation", "version_row", "VERSIONS", "THELEN_TAGS",
           "NEW_DEFAULTS"]

#: The element tags read as Thelen 2003 muscles.
THELEN_TAGS: tuple[str, ...] = ("Thelen2003Muscle", "Thelen2003Muscle_Deprecated")

# field -> OpenSim property names, preferred first, for each (element kind, formulation) reading.
# "old": a 2.x Thelen2003Muscle or a Thelen2003Muscle_Deprecated; "new": a 3.x/4.x Thelen2003Muscle.
_CORE_XML: dict[str, tuple[str, ...]] = {
    "max_isometric_force": ("max_isometric_force",),
    "optimal_fiber_length": ("optimal_fiber_length",),
    "tendon_slack_length": ("tendon_slack_length",),
}
_OLD_XML: dict[str, tuple[str, ...]] = {  # old element, read as opensim2
    **_CORE_XML,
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
# new element, read as opensim2 (the mapping of an explicit formulation="opensim2"): no
# Vmax/Vmax0/damping; vmax is max_contraction_velocity, vmax0 and damping are derived.
_NEW_XML: dict[str, tuple[str, ...]] = {
    **{k: v for k, v in _OLD_XML.items() if k not in ("vmax", "vmax0", "damping")},
    "pennation_angle_at_optimal": ("pennation_angle_at_optimal",),
    "vmax": ("max_contraction_velocity",),
}
_OPENSIM4_ONLY: dict[str, tuple[str, ...]] = {
    "minimum_activation": ("minimum_activation",),
    "fv_linear_extrap_threshold": ("fv_linear_extrap_threshold",),
    "maximum_pennation_angle": ("maximum_pennation_angle",),
}
_NEW4_XML: dict[str, tuple[str, ...]] = {  # new element, read as opensim4
    **{k: v for k, v in _NEW_XML.items() if k != "vmax"},
    "max_contraction_velocity": ("max_contraction_velocity",),
    **_OPENSIM4_ONLY,
}
_OLD4_XML: dict[str, tuple[str, ...]] = {  # old element, read as opensim4 (explicit)
    **{k: v for k, v in _OLD_XML.items() if k not in ("vmax", "vmax0", "damping")},
    "max_contraction_velocity": ("Vmax", "max_contraction_velocity"),
    **_OPENSIM4_ONLY,
}

#: Defaults of the 3.x/4.x ``Thelen2003Muscle`` (``constructProperties`` at
#: v3.2.0 and 4.6) under the opensim2 field names, for the fields it has:
#: what ``formulation="opensim2"`` takes for a 3.x/4.x muscle that omits them
#: (``vmax0`` and ``damping`` are derived, see the module docstring).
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
_NEW_DAMPING = DEFAULTS["damping"]  # OpenSim 2.x's 0.05
_VMAX0_RATIO = DEFAULTS["vmax0"] / DEFAULTS["vmax"]  # OpenSim 2.x's 5/10
_CORE_FIELDS = ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length", "pennation_angle_at_optimal")

_OTHER_MUSCLE = re.compile(r"Muscle(_Deprecated)?$")


#: The OpenSim document Versions (``<OpenSimDocument Version=N>``), the one map of this package
#: (docs/opensim3.md, docs/trials.md; from opensim-core's history): ``(lowest, highest, era, formulations,
#: who writes it)`` in increasing order. ``formulations``: the models of ``Thelen2003Muscle`` that the
#: OpenSim writing that Version ran, the default (the one :func:`native_formulation` gives) first.
VERSIONS: tuple[tuple[int, int, str, tuple[str, ...], str], ...] = (
    (0, 20302, "2.x", ("opensim2",), "OpenSim 2.x"),
    (20303, 20303, "3.x", ("opensim3", "opensim3.0"),
     "OpenSim 3.0's development builds of 2012, a format that many files shipped with 3.x keep"),
    (20304, 29999, "3.x", ("opensim3", "opensim3.0"), "no known OpenSim writes it; taken as 3.x"),
    (30000, 30000, "3.x", ("opensim3", "opensim3.0"),
     "OpenSim 3.x: every 3.x release writes 30000, which cannot tell 3.0 from 3.1-3.3"),
    (30001, 30499, "3.x", ("opensim3", "opensim3.0"), "no known OpenSim writes it; taken as 3.x"),
    (30500, 30512, "3.x", ("opensim3",),
     "an OpenSim 4.0 development build of 2014-05 to 2017-01, which still clamped the excitation as 3.1-3.3"),
    (30513, 39999, "3.x", ("opensim4",),
     "an OpenSim 4.0 development build of 2017-03 on, with 4.x's activation rule"),
    (40000, 2**63, "4.x", ("opensim4",), "OpenSim 4.x"),
)


def version_row(version: int) -> tuple[int, int, str, tuple[str, ...], str]:
    """The row of :data:`VERSIONS` that holds a document Version (below 0: the first).

    >>> version_row(30000)[3]
    ('opensim3', 'opensim3.0')
    >>> [version_row(v)[3][0] for v in (20302, 20303, 30000, 30512, 30513, 40000, 40600)]
    ['opensim2', 'opensim3', 'opensim3', 'opensim3', 'opensim4', 'opensim4', 'opensim4']
    """
    return next((row for row in VERSIONS if version <= row[1]), VERSIONS[-1])


def opensim_era(version: int) -> str:
    """The OpenSim file format ("2.x", "3.x", "4.x") of a document Version (:data:`VERSIONS`).

    20302 is OpenSim 2.4; 20303 was written by the 3.0 development builds and
    is kept by many files shipped with 3.x, so it counts as 3.x; 30000-39999
    is 3.x (30500-39999 were written by OpenSim 4.0 development builds, in a
    3.x-numbered format); >= 40000 is 4.x.
    """
    return version_row(version)[2]


def native_formulation(tag: str, version: int) -> tuple[str, str]:
    """(formulation, why) of a Thelen element read without an override (:data:`VERSIONS`, docs/opensim3.md).

    ``Thelen2003Muscle_Deprecated`` is OpenSim 2.x's model in every file. A
    ``Thelen2003Muscle`` gets the model of the OpenSim that writes the
    file's Version: ``"opensim2"`` up to 20302 (2.x); ``"opensim3"`` (OpenSim
    3.1-3.3: the 4.x model with the excitation clamped to [minimum_activation,
    1] in the activation ODE) from 20303 to 30512, since every 3.x release
    writes 30000 and the 4.0 development builds up to 30512 still clamped;
    ``"opensim4"`` from 30513 (2017-03, "removing internal (silent) clamping of
    Muscle controls") on. Version 30000 cannot tell OpenSim 3.0 from 3.1-3.3,
    whose activation rules differ: ``formulation="opensim3.0"`` (``--formulation
    opensim3.0``) follows 3.0.

    >>> native_formulation("Thelen2003Muscle", 40000)
    ('opensim4', 'Thelen2003Muscle in a Version 40000 file (OpenSim 4.x)')
    >>> native_formulation("Thelen2003Muscle", 20302)[0], native_formulation("Thelen2003Muscle_Deprecated", 40600)[0]
    ('opensim2', 'opensim2')
    >>> print(native_formulation("Thelen2003Muscle", 30000)[1])
    Thelen2003Muscle in a Version 30000 file (OpenSim 3.x: every 3.x release writes 30000, which cannot tell 3.0 from 3.1-3.3; read as OpenSim 3.1-3.3's model, the excitation clamped to [minimum_activation, 1]; formulation opensim3.0 follows OpenSim 3.0)
    """
    if tag == "Thelen2003Muscle_Deprecated":
        return "opensim2", f"Thelen2003Muscle_Deprecated (OpenSim 2.x's model) in a Version {version} file"
    _, _, _, forms, who = version_row(version)
    form = forms[0]
    if form == "opensim3":
        who += "; read as OpenSim 3.1-3.3's model, the excitation clamped to [minimum_activation, 1]"
        if "opensim3.0" in forms:
            who += "; formulation opensim3.0 follows OpenSim 3.0"
    return form, f"Thelen2003Muscle in a Version {version} file ({who})"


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
    muscles : dict[str, MuscleParams | MuscleParams3 | MuscleParams30 | MuscleParams4]
        Muscle name -> parameters (of the muscle's formulation), in file order.
    muscle_types : dict[str, str]
        Muscle name -> element tag (``Thelen2003Muscle`` or ``..._Deprecated``).
    formulation : dict[str, tuple[str, str]]
        Muscle name -> (``"opensim2"``, ``"opensim3"``, ``"opensim3.0"`` or ``"opensim4"``, why).
    skipped : list[tuple[str, str]]
        ``(name, type)`` of the other forces and muscles in the ForceSet.
    unused : dict[str, dict[str, str]]
        Muscle name -> {XML property: text} of properties that the muscle's
        formulation does not have (or that another property supersedes).
    assumed : dict[str, dict[str, float]]
        Muscle name -> {field: value} of fields given neither by the muscle nor
        by a ``<defaults>`` block (a default, or a value derived by a mapping).
    assumed_reason : dict[str, dict[str, str]]
        Muscle name -> {field: where its assumed value comes from}.
    inherited : dict[str, dict[str, float]]
        Muscle name -> {field: value} of fields taken from the ``<defaults>`` block.
    """

    def __init__(
        self,
        path: Path,
        name: str,
        version: int,
        muscles: dict[str, BaseParams],
        muscle_types: dict[str, str],
        skipped: list[tuple[str, str]],
        unused: dict[str, dict[str, str]],
        assumed: dict[str, dict[str, float]],
        inherited: dict[str, dict[str, float]],
        formulation: dict[str, tuple[str, str]] | None = None,
        assumed_reason: dict[str, dict[str, str]] | None = None,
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
        self.formulation = formulation if formulation is not None else {
            n: (p.formulation, "given") for n, p in muscles.items()
        }
        self.assumed_reason = assumed_reason if assumed_reason is not None else {
            n: {f: "" for f in a} for n, a in assumed.items()
        }

    @property
    def names(self) -> list[str]:
        """Muscle names, in file order."""
        return list(self.muscles)

    @property
    def formulations(self) -> list[str]:
        """The formulations of the muscles, each once, in order of first appearance."""
        return list(dict.fromkeys(f for f, _ in self.formulation.values()))

    def __len__(self) -> int:
        return len(self.muscles)

    def __iter__(self) -> Iterator[str]:
        return iter(self.muscles)

    def __contains__(self, name: object) -> bool:
        return name in self.muscles

    def __getitem__(self, name: str) -> BaseParams:
        """The parameters of one muscle; UnknownMuscleError if the model lacks it."""
        try:
            return self.muscles[name]
        except (KeyError, TypeError):
            raise self._unknown(name) from None

    def _names(self, names: Iterable[str] | str | None) -> list[str]:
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
        for n in names:
            self[n]  # UnknownMuscleError with close matches
        return names

    def params(self, names: Iterable[str] | str | None = None) -> BaseParams:
        """The muscles ``names`` (default: all, in file order) stacked: fields of shape (N,).

        A single name (a str) gives shape (1,). Unknown names raise
        UnknownMuscleError listing close matches and the available names.
        The muscles must be of one formulation: a selection with muscles of
        both raises ValueError naming the muscles of each (split them with
        :meth:`params_by_formulation`, or read the file with
        ``read_osim(path, formulation=...)``).
        """
        names = self._names(names)
        groups = self.params_by_formulation(names)
        if len(groups) > 1:
            listed = "; ".join(f"{f}: {', '.join(ns)}" for f, (ns, _) in groups.items())
            raise ValueError(
                f"{self.path}: the muscles are of {len(groups)} formulations ({listed}); a set of muscles is of one "
                "formulation: select muscles of one, split them with params_by_formulation(), or read the file "
                "with read_osim(path, formulation=...) (one of 'opensim2', 'opensim3', 'opensim3.0', 'opensim4')"
            )
        return next(iter(groups.values()))[1]

    def params_by_formulation(self, names: Iterable[str] | str | None = None) -> dict[str, tuple[list[str], BaseParams]]:
        """{formulation: (muscle names, their stacked parameters)} of the muscles ``names``
        (default: all), in order of first appearance; names keep their given order."""
        names = self._names(names)
        split: dict[str, list[str]] = {}
        for n in names:
            split.setdefault(self[n].formulation, []).append(n)
        return {f: (ns, params_class(f).stack([self[n] for n in ns])) for f, ns in split.items()}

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
        counts: dict[str, int] = {}
        for f, _ in self.formulation.values():
            counts[f] = counts.get(f, 0) + 1
        forms = ", ".join(f"{c} {f}" for f, c in counts.items()) or "none"
        return (
            f"OsimModel(name={self.name!r}, path={str(self.path)!r}, version={self.version} "
            f"({self.opensim_version}), {len(self.muscles)} muscles [{shown}] ({forms}), "
            f"{len(self.skipped)} skipped, {n_assumed} with assumed values)"
        )


def _leaf_props(element: ET.Element, where: str) -> tuple[dict[str, str], dict[str, ET.Element]]:
    """The children of an element: ``({tag: stripped text} of the text-only ones, {tag: element} of the others)``."""
    props: dict[str, str] = {}
    nested: dict[str, ET.Element] = {}
    for child in element:
        if len(child):
            nested.setdefault(child.tag, child)
            continue
        if child.tag in props:
            raise FileFormatError(f"{where}: property <{child.tag}> appears twice")
        props[child.tag] = leaf_text(child)
    return props, nested


def _walk(element: ET.Element) -> Iterator[tuple[ET.Element, ET.Element]]:
    """(parent, child) pairs under element, in document order, without entering
    ``<defaults>`` blocks or the Thelen muscles themselves (iterative: any depth)."""
    stack: list[tuple[ET.Element, Iterator[ET.Element]]] = [(element, iter(element))]
    while stack:
        parent, children = stack[-1]
        child = next(children, None)
        if child is None:
            stack.pop()
            continue
        yield parent, child
        if child.tag != "defaults" and child.tag not in THELEN_TAGS and len(child):
            stack.append((child, iter(child)))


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


def _reading(tag: str, version: int, formulation: str) -> tuple[dict[str, tuple[str, ...]], dict[str, tuple[float, str]], bool]:
    """(field -> XML names, field -> (default, reason), whether vmax0/damping are derived) of one reading."""
    era = opensim_era(version)
    old = tag == "Thelen2003Muscle_Deprecated" or era == "2.x"
    core = "the OpenSim default (all versions)"
    if old:
        src = "the Thelen2003Muscle_Deprecated default (OpenSim 2.x's)" if tag != "Thelen2003Muscle" else "the OpenSim 2.x default"
        two = {f: (v, core if f in _CORE_FIELDS else src) for f, v in DEFAULTS.items()}
        if formulation == "opensim2":
            return _OLD_XML, two, False
        dflt = {f: two[f] for f in _OLD4_XML if f in two}
        dflt["max_contraction_velocity"] = (DEFAULTS["vmax"], src.replace("default", "default of Vmax"))
        for f in _OPENSIM4_ONLY:
            dflt[f] = (DEFAULTS_OPENSIM4[f], "the OpenSim 4.6 default (not a property of the 2.x model)")
        return _OLD4_XML, dict(dflt), False
    if era == "3.x":
        src = "the OpenSim 3.x default (v3.2.0's, = 4.6's)"
        fixed = "fixed in OpenSim 3.x (= the 4.6 default)"
    else:
        src = fixed = "the OpenSim 4.x default"
    four = {f: (v, core if f in _CORE_FIELDS else (fixed if f in _OPENSIM4_ONLY else src)) for f, v in DEFAULTS_OPENSIM4.items()}
    if formulation != "opensim2":  # opensim3, opensim3.0 and opensim4 have the same fields
        return _NEW4_XML, four, False
    dflt = {f: (NEW_DEFAULTS[f], four[f if f != "vmax" else "max_contraction_velocity"][1]) for f in _NEW_XML}
    return _NEW_XML, dflt, True


def _resolve(
    path: Path, version: int, tag: str, name: str, element: ET.Element, default: ET.Element | None, formulation: str
) -> tuple[BaseParams, dict[str, str], dict[str, float], dict[str, str], dict[str, float]]:
    """Parameters, unused properties, assumed fields (values, reasons) and inherited fields of one muscle."""
    where = f"{path}: muscle {name!r} ({tag})"
    own, own_nested = _leaf_props(element, where)
    dwhere = f"{path}: <defaults> {tag} (used by muscle {name!r})"
    dflt, dflt_nested = _leaf_props(default, dwhere) if default is not None else ({}, {})
    cls = params_class(formulation)
    table, fallback, derived = _reading(tag, version, formulation)

    values: dict[str, float] = {}
    assumed: dict[str, float] = {}
    reason: dict[str, str] = {}
    inherited: dict[str, float] = {}
    consumed: set[str] = set()
    for field, xml_names in table.items():
        for props, nested, loc, store in ((own, own_nested, where, None), (dflt, dflt_nested, dwhere, inherited)):
            for n in xml_names:
                if n in nested:  # a property of the model that holds elements, not a value
                    if n in props:
                        raise FileFormatError(f"{loc}: property <{n}> appears twice")
                    value_text(nested[n], f"{loc}: <{n}>")
            hit = next((n for n in xml_names if n in props), None)
            if hit is not None:
                value = parse_float(props[hit], f"{loc}: <{hit}>")
                try:
                    _check_field(cls, field, value)
                except ValueError as exc:
                    raise FileFormatError(f"{loc}: <{hit}> = {shown(props[hit])} is invalid: {exc}") from None
                values[field] = value
                consumed.add(hit)
                if store is not None:
                    store[field] = value
                break
        else:
            values[field], reason[field] = fallback[field]
            assumed[field] = values[field]
    if derived:  # formulation="opensim2" on a 3.x/4.x element
        why = f"thelen's opensim2 reading of a {opensim_era(version)} Thelen2003Muscle"
        values["vmax0"] = assumed["vmax0"] = values["vmax"] * _VMAX0_RATIO
        reason["vmax0"] = f"vmax / 2, OpenSim 2.x's ratio ({why})"
        values["damping"] = assumed["damping"] = _NEW_DAMPING
        reason["damping"] = f"OpenSim 2.x's default ({why})"
    unused = {k: v for k, v in {**dflt, **own}.items() if k not in consumed}
    try:
        params = cls(**{f: values[f] for f in cls.FIELDS})
    except ValueError as exc:  # a rule tying fields together (fv_linear_extrap_threshold > 1/Flen)
        raise FileFormatError(f"{where}: invalid parameters: {exc}") from None
    order = {f: i for i, f in enumerate(cls.FIELDS)}
    assumed = dict(sorted(assumed.items(), key=lambda kv: order[kv[0]]))
    reason = {f: reason[f] for f in assumed}
    return params, unused, assumed, reason, inherited


def read_osim(path: str | os.PathLike, formulation: str | None = None) -> OsimModel:
    """Read the Thelen 2003 muscles of an OpenSim ``.osim`` model (see the module docstring).

    ``formulation`` (``"opensim2"``, ``"opensim3"``, ``"opensim3.0"`` or
    ``"opensim4"``) reads every muscle as that formulation; ``None`` (the
    default) picks by element and version (:func:`native_formulation`).
    """
    if formulation is not None and formulation not in FORMULATIONS:
        params_class(formulation)  # ValueError naming the choices
    p, version, model = parse_document(path, "Model")
    forceset = model.find("ForceSet")
    if forceset is None:
        raise FileFormatError(f"{p}: the model has no <ForceSet> (no muscles to read)")
    if forceset.get("file", "").strip() and forceset.find("objects") is None:
        raise FileFormatError(
            f"{p}: the <ForceSet> refers to the external file {forceset.get('file')!r}, which read_osim does not follow"
        )
    defaults = _default_objects(model, forceset)

    muscles: dict[str, BaseParams] = {}
    types: dict[str, str] = {}
    forms: dict[str, tuple[str, str]] = {}
    unused: dict[str, dict[str, str]] = {}
    assumed: dict[str, dict[str, float]] = {}
    reasons: dict[str, dict[str, str]] = {}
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
            native, why = native_formulation(el.tag, version)
            if formulation is None:
                forms[name] = (native, why)
            elif formulation == native:
                forms[name] = (native, f"formulation={formulation!r} requested; also the default for a {why}")
            else:
                forms[name] = (formulation, f"formulation={formulation!r} requested (the default for a {why} is {native!r})")
            params, unused[name], assumed[name], reasons[name], inherited[name] = _resolve(
                p, version, el.tag, name, el, defaults.get(el.tag), forms[name][0]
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
        formulation=forms,
        assumed_reason=reasons,
    )
