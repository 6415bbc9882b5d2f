"""Read excitations from an OpenSim ControlSet file (``controls.xml``).

CMC writes one ``<ControlLinear name="MUSCLE.excitation">`` per actuator,
under ``<OpenSimDocument><ControlSet><objects>`` (a file whose root is the
``<ControlSet>`` itself, as older OpenSim wrote them, is read too, as OpenSim
4.6 reads it: see ``thelen.io._xml``), with its nodes in
``<x_nodes><ControlLinearNode><t>..</t><value>..</value></ControlLinearNode>``.
``use_steps=true`` means a step function: node i+1's value holds on
``(t_i, t_i+1]`` (``OpenSim/Simulation/Control/ControlLinear.cpp``), which is
:meth:`thelen.Signal.steps`; ``use_steps=false`` is linear interpolation,
:meth:`thelen.Signal.linear`. A property a control omits comes from the
ControlSet's ``<defaults><ControlLinear>`` block, else
OpenSim's default (``use_steps=false``). A control with a single node is a
constant (``Signal.constant``); a ``ControlConstant`` is read as a constant too.

The signals are defined on the span of the nodes only; OpenSim's
``extrapolate`` flag is not reproduced. Every problem (no ``x_nodes``, a node
without ``t`` or ``value``, non-numeric text, times that do not increase, an
unsupported control type, duplicate names, a number that is not ASCII
decimal, a ``<t>``/``<value>``/``<use_steps>`` holding elements instead of
text, knots too close together for a signal) raises FileFormatError naming
the file, the control and the problem.
"""

from __future__ import annotations

import difflib
import math
import os
import xml.etree.ElementTree as ET
from typing import Mapping

import numpy as np

from ..errors import FileFormatError, UnknownMuscleError
from ..signal import Signal
from ._xml import parse_bool, parse_document, parse_float, value_text

__all__ = ["read_controls", "controls_for", "control_name"]


def _defaults(holder: ET.Element) -> dict[str, ET.Element]:
    """tag -> default object of the holder's ``<defaults>`` block(s)."""
    return {obj.tag: obj for block in holder.findall("defaults") for obj in block}


def _control_linear(where: str, el: ET.Element, default: ET.Element | None) -> Signal:
    use_steps_el = el.find("use_steps")
    if use_steps_el is None and default is not None:
        use_steps_el = default.find("use_steps")
    use_steps = False if use_steps_el is None else parse_bool(value_text(use_steps_el, f"{where}: <use_steps>"), f"{where}: <use_steps>")

    nodes_el = el.find("x_nodes")
    if nodes_el is None:
        raise FileFormatError(f"{where}: no <x_nodes> (the control has no values)")
    nodes = nodes_el.findall("ControlLinearNode")
    if not nodes:
        raise FileFormatError(f"{where}: <x_nodes> has no <ControlLinearNode>")
    times: list[float] = []
    values: list[float] = []
    for k, node in enumerate(nodes):
        for tag, out in (("t", times), ("value", values)):
            sub = node.find(tag)
            if sub is None:
                raise FileFormatError(f"{where}: node {k} has no <{tag}>")
            out.append(parse_float(value_text(sub, f"{where}: node {k} <{tag}>"), f"{where}: node {k} <{tag}>"))
    t = np.array(times)
    v = np.array(values)
    if not (np.isfinite(t).all() and np.isfinite(v).all()):
        raise FileFormatError(f"{where}: node times and values must be finite")
    if t.size == 1:
        return Signal.constant(v[0])
    d = np.diff(t)
    if (d <= 0).any():
        k = int(np.argmax(d <= 0))
        raise FileFormatError(
            f"{where}: node times must be strictly increasing, but node {k + 1} has t={float(t[k + 1])!r} "
            f"after node {k} at t={float(t[k])!r}"
        )
    try:
        return Signal.steps(t, v) if use_steps else Signal.linear(t, v)
    except ValueError as exc:  # knots too close together for their span (see Signal)
        raise FileFormatError(f"{where}: {exc}") from None


def read_controls(path: str | os.PathLike) -> dict[str, Signal]:
    """The controls of a ControlSet file: {name as written: Signal}, in file order."""
    p, _version, cset = parse_document(path, "ControlSet", bare=True)
    defaults = _defaults(cset)
    objects = cset.find("objects")
    if objects is None:
        raise FileFormatError(f"{p}: the <ControlSet> has no <objects>")
    out: dict[str, Signal] = {}
    for el in objects:
        name = (el.get("name") or "").strip()
        if not name:
            raise FileFormatError(f"{p}: a <{el.tag}> has no name attribute")
        where = f"{p}: control {name!r} ({el.tag})"
        if name in out:
            raise FileFormatError(f"{p}: two controls are named {name!r}")
        if el.tag == "ControlLinear":
            out[name] = _control_linear(where, el, defaults.get("ControlLinear"))
        elif el.tag == "ControlConstant":
            sub = el.find("value")
            if sub is None:
                raise FileFormatError(f"{where}: no <value>")
            value = parse_float(value_text(sub, f"{where}: <value>"), f"{where}: <value>")
            if not math.isfinite(value):
                raise FileFormatError(f"{where}: <value> {value!r} is not finite")
            out[name] = Signal.constant(value)
        else:
            raise FileFormatError(f"{where}: control type {el.tag} is not supported (ControlLinear, ControlConstant)")
    return out


def control_name(controls: Mapping[str, Signal], muscle: str) -> str:
    """The key of a muscle's control: ``muscle`` itself or ``muscle.excitation``.

    Raises UnknownMuscleError listing the available control names.
    """
    for key in (muscle, f"{muscle}.excitation"):
        if key in controls:
            return key
    close = difflib.get_close_matches(f"{muscle}.excitation", list(controls), n=3, cutoff=0.6)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    shown = ", ".join(controls) or "none"
    raise UnknownMuscleError(
        f"no control for muscle {muscle!r} (tried {muscle!r}, {muscle + '.excitation'!r}){hint} Controls: {shown}"
    )


def controls_for(controls: Mapping[str, Signal], muscle: str) -> Signal:
    """The excitation Signal of a muscle: the control ``muscle`` or ``muscle.excitation``."""
    return controls[control_name(controls, muscle)]
