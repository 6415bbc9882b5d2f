"""Plain-text tables and summaries for the command line (``thelen info``, ``simulate``, ``equilibrium``)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Sequence

if TYPE_CHECKING:  # numpy loads when a summary is made, not with the command line
    import numpy as np

__all__ = ["table", "grouped", "formulation_lines", "groups_by_formulation", "model_summary"]


def table(headers: Sequence[str], rows: Sequence[Sequence[str]], align: str | None = None) -> str:
    """A plain-text table; align is one of 'l'/'r' per column (default: first left, others right)."""
    align = align or "l" + "r" * (len(headers) - 1)
    widths = [max(len(str(h)), *(len(str(r[j])) for r in rows)) if rows else len(str(h)) for j, h in enumerate(headers)]

    def fmt(cells):
        return "  ".join(str(c).ljust(w) if a == "l" else str(c).rjust(w) for c, w, a in zip(cells, widths, align)).rstrip()

    return "\n".join([fmt(headers), fmt(["-" * w for w in widths]), *(fmt(r) for r in rows)])


def grouped(per_muscle: dict[str, dict[Any, Any]], show: Callable[[Any, Any], str]) -> str:
    """'  key=value (all 9 muscles)' lines, grouping the muscles that share an entry."""
    groups: dict[str, list[str]] = {}
    for name, entries in per_muscle.items():
        for k, v in entries.items():
            groups.setdefault(show(k, v), []).append(name)
    if not groups:
        return "  none"
    n = len(per_muscle)
    lines = []
    for entry, who in groups.items():
        if len(who) == n:
            where = f"all {n} muscles" if n > 1 else "the muscle"
        else:
            where = ", ".join(who) if len(who) <= 4 else f"{len(who)} muscles: {', '.join(who[:4])}, ..."
        lines.append(f"  {entry}  ({where})")
    return "\n".join(lines)


def formulation_lines(model, names: Sequence[str]) -> str:
    """'  opensim4: why  (all 9 muscles)' lines: the formulation of each muscle and why."""
    return grouped({n: {model.formulation[n][0]: model.formulation[n][1]} for n in names}, lambda k, v: f"{k}: {v}")


def groups_by_formulation(model, names: Sequence[str]) -> list[tuple[str, np.ndarray]]:
    import numpy as np

    """[(formulation, indices into names)], in order of first appearance."""
    order: dict[str, list[int]] = {}
    for i, n in enumerate(names):
        order.setdefault(model[n].formulation, []).append(i)
    return [(f, np.array(idx)) for f, idx in order.items()]


def _short_table() -> dict[str, tuple[str, str]]:
    from .params import FIELD_INFO, FIELD_INFO_OPENSIM4

    return {name: (f.symbol, "deg" if f.unit == "rad" else f.unit)
            for table in (FIELD_INFO, FIELD_INFO_OPENSIM4) for name, f in table.items()}


#: Each parameter's symbol and the unit it is shown in (the core's table; angles in degrees).
def __getattr__(name: str) -> Any:
    """``SHORT``: field -> (symbol, unit) of thelen info's tables, built from thelen.params when first asked for."""
    if name == "SHORT":
        globals()["SHORT"] = table = _short_table()
        return table
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _fmt(field: str, v: float) -> str:
    import numpy as np

    if field in ("pennation_angle_at_optimal", "maximum_pennation_angle"):
        return f"{np.degrees(v):.2f}"
    return f"{v:.6g}"


def _short(f: str) -> tuple[str, str]:
    return __getattr__("SHORT").get(f, (f, "")) if "SHORT" not in globals() else globals()["SHORT"].get(f, (f, ""))


def model_summary(m, names: Sequence[str]) -> list[str]:
    """The lines of ``thelen info``: version, formulations, a table of the muscles, shared,
    skipped, unused, assumed and inherited values."""
    params = {n: m[n] for n in names}
    out = [f"{m.path}: model {m.name!r}, OpenSim document Version {m.version} ({m.opensim_version})",
           f"{len(m.muscles)} Thelen 2003 muscle(s)" + (f", {len(names)} shown" if len(names) != len(m.muscles) else ""),
           "Formulation (why):", formulation_lines(m, names)]
    groups = [(f, [names[i] for i in idx]) for f, idx in groups_by_formulation(m, names)]
    varying: list[str] = []
    shared: list[tuple[str, list[str], list[str]]] = []
    for form, members in groups:
        fields = params[members[0]].FIELDS
        vary = [f for f in fields[4:] if len({float(getattr(params[n], f)) for n in members}) > 1]
        varying += [f for f in vary if f not in varying]
        shared.append((form, members, [f for f in fields[4:] if f not in vary]))
    shown = list(params[names[0]].FIELDS[:4]) + varying
    headers = ["muscle", "type", "formulation"] + [f"{_short(f)[0]} ({_short(f)[1]})" if _short(f)[1] else _short(f)[0]
                                                   for f in shown]

    def cell(n: str, f: str) -> str:
        return _fmt(f, float(getattr(params[n], f))) if f in params[n].FIELDS else "-"

    rows = [[n, m.muscle_types.get(n, ""), m.formulation[n][0]] + [cell(n, f) for f in shown] for n in names]
    out += ["", table(headers, rows, "lll" + "r" * len(shown))]
    for form, members, same in shared:
        if not same:
            continue
        who = "the muscle" if len(members) == 1 else f"all {len(members)} muscles" if len(groups) == 1 else f"the {len(members)} {form} muscles"
        if len(groups) > 1 and len(members) == 1:
            who = f"the {form} muscle"
        out += ["", f"Shared by {who}:"]
        p0 = params[members[0]]
        for f in same:
            unit = f" {_short(f)[1]}" if _short(f)[1] else ""
            out.append(f"  {f:28s} {_fmt(f, float(getattr(p0, f)))}{unit}  ({_short(f)[0]})")
    out.append("")
    if m.skipped:
        out.append(f"Skipped (not Thelen 2003 muscles, {len(m.skipped)}): " + ", ".join(f"{n} ({t})" for n, t in m.skipped))
    else:
        out.append("Skipped: none (every force of the ForceSet is a Thelen 2003 muscle)")
    out += ["Unused properties (in the file, not parameters of the muscle's formulation):",
            grouped({n: m.unused.get(n, {}) for n in names}, lambda k, v: f"{k}={v}"),
            "Assumed values (not in the file; where each comes from):",
            grouped({n: {(k, m.assumed_reason.get(n, {}).get(k, "")): v for k, v in m.assumed.get(n, {}).items()}
                     for n in names}, lambda k, v: f"{k[0]}={v:g}" + (f" [{k[1]}]" if k[1] else ""))]
    inherited = {n: m.inherited.get(n, {}) for n in names}
    if any(inherited.values()):
        out += ["Inherited from the model's <defaults> block:", grouped(inherited, lambda k, v: f"{k}={v:g}")]
    return out


def simulation_summary(trial, result, wall: float) -> list[str]:
    import numpy as np

    """The lines ``thelen simulate`` prints after a run: the work, the formulations, a row per
    muscle (peak tendon force, fiber length and activation ranges), what the trial assumed."""
    names, m = trial.names, trial.model
    st = result.stats
    out = [f"simulated {len(names)} muscle(s) of {m.path.name} over [{trial.t0:g}, {trial.t1:g}] s, {trial.t.size} output "
           f"times, {int(np.sum(st['n_accepted']))} steps, {wall:.3f} s wall", "formulation (why):", formulation_lines(m, names)]
    tf = np.atleast_2d(result.tendon_force) if "tendon_force" in result else None
    lm, act = np.atleast_2d(result.fiber_length), np.atleast_2d(result.activation)
    rows = [[nm, f"{tf[i].max():.1f}" if tf is not None else "-", f"{lm[i].min() * 1e3:.2f} .. {lm[i].max() * 1e3:.2f}",
             f"{act[i].min():.3f} .. {act[i].max():.3f}", trial.formulation[nm][0]] for i, nm in enumerate(names)]
    out.append(table(["muscle", "peak tendon force (N)", "fiber length (mm)", "activation", "formulation"], rows, "lrrrl"))
    return out + ["assumed:"] + [f"  {a}" for a in trial.assumed]
