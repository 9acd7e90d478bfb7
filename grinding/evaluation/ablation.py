"""What each of our additions to the paper's law buys: ``grinding-bench --ablation``.

Rows, on ``Paper`` (the whole path) and ``Short`` (one 3 cm stroke):
the paper's controller as printed (``PaperAsPrinted``), each addition alone
on top of it, the default controller (every addition it has on), the
default less each of those, and the default plus each addition it leaves
off (``Addition.on``: the wrist-moment compensation, which rings). Every
row runs with the safety supervisor recording only
(``safety.enabled: false``: the paper has none, and a trip would cut the run
short; the column ``would trip`` says what the default's supervisor would
have done), and otherwise the scenario's sensors, noise and process force.
Then, on ``UnknownTilt`` (the real wall pitched 3 degrees, the controller
told it is flat), the paper's law, the default, and the default with a
stiff wrist: what the compliant wrist does.

An addition is its scenario fields set to the default scenario's values
(``ADDITIONS``; their off values are ``PaperAsPrinted``'s), or to its own
``on`` values for one the default leaves off. The runs go
through ``grinding.evaluation.studies`` (Dask). ``AblationMarkdown`` writes
the table and, per addition, what it changes alone and what removing it from
the default (or adding it, for one the default leaves off) costs, from the
numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from grinding.config import LoadScenario
from grinding.config.outputs import WriteText
from grinding.evaluation.metrics import WriteStrictJson
from grinding.evaluation.studies import Finite, RunPoints, SweepPoint

AS_PRINTED = "PaperAsPrinted"
DEFAULT = "Paper"


@dataclass(frozen=True)
class Addition:
    """One addition of ours: its name, the scenario fields that switch it, what it does.

    ``requires`` names the additions it cannot act without (approach braking
    is the force damping applied earlier: without D_f it does nothing): a
    row that turns it on alone turns those on too, and a row that removes
    one of those from the default removes it as well.

    ``on``, for an addition the default scenario leaves off, gives its
    fields' values when it is on (as ``--set`` text, one per field); empty,
    the default scenario's values are the on values.
    """

    name: str
    fields: tuple[str, ...]
    what: str
    requires: tuple[str, ...] = ()
    on: tuple[str, ...] = ()

    @property
    def in_default(self) -> bool:
        """Whether the default controller has it on."""
        return not self.on


ADDITIONS = (
    Addition("force_damping", ("gains.force_damping_Ns_per_m",),
             "damping D_f along the force direction from the first felt contact "
             "(F_cmd -= D_f v_n; Eq. 7 has none)"),
    Addition("approach_braking", ("gains.approach_damping",),
             "D_f also before the contact: through S_f it brakes the approach in the transition "
             "range (velocity-proportional impact control, not the transition itself)",
             requires=("force_damping",)),
    Addition("matched_feedback", ("gains.force_feedback",),
             "Eq. 7's error against the reference through the same moving average, from the "
             "felt contact on (as printed: against F_d, from the start)"),
    Addition("contact_latch", ("transition.contact_latch",),
             "the felt contact latches t_impact too (as printed: only S_f reaching 1)"),
    Addition("distance_filter", ("transition.distance_filter_time_s",),
             "D_wall fused with the arm's kinematics before Eq. 9: the measured distance's "
             "noise averaged, the motion carried without lag (as printed: the measured D_wall)"),
    Addition("ramp_from_contact", ("gains.force_ramp_start",),
             "Eq. 13's ramp starts at the felt contact, F_d holding F_0 from t_impact until then "
             "(as printed: the ramp from t_impact, S_f reaching 1, in free space if the distance "
             "says so early)"),
    Addition("approach_schedule", ("transition.approach_schedule",),
             "the approach's speed scheduled by D_wall down to a 2 mm/s creep, the damping "
             "relative to the path's speed, F_d holding the touch force D_f v_c until the felt "
             "contact (as printed: the approach at the path's speed)",
             requires=("force_damping", "approach_braking", "ramp_from_contact")),
    Addition("disc_point", ("gains.position_point",),
             "Eq. 8 regulates the disc face's centre, shifted by the lever to the wrist centre "
             "(as printed: the wrist centre h_c itself)"),
    Addition("wrist_tracking", ("gains.wrist_setpoint",),
             "Eq. 14's wrist setpoints recomputed each tick to put the disc flat on the wall "
             "(as printed: fixed at the start pose's)"),
    Addition("wrist_lead", ("gains.wrist_setpoint_lead",),
             "the flat-on-wall setpoints sent the KUKA damping's lag ahead, so the compliant "
             "wrist does not trail them while the arm moves (as printed: no such setpoints)",
             requires=("wrist_tracking",)),
    Addition("moment_compensation", ("gains.wrist_moment_compensation",),
             "the wrist motors cancel the measured lateral force's moment about the wrist "
             "centre (the paper's outlook; off by default: it rings, see robustness.md)",
             on=("true",)),
)
# The additions the default controller has on.
IN_DEFAULT = frozenset(a.name for a in ADDITIONS if a.in_default)
RECORD_ONLY = "safety.enabled=false"
# The columns of the tables: (metric key, header, digits).
COLUMNS = (
    ("completed", "completed", None),
    ("contact_speed_mm_s", "contact speed [mm/s]", 1),
    ("impact_excess_N", "impact excess [N]", 1),
    ("touchdown_peak_N", "touch-down peak [N]", 1),
    ("force_error_ramp_max_N", "ramp error max [N]", 1),
    ("contact_force_max_N", "max force [N]", 1),
    ("force_error_true_rms_N", "true F err rms [N]", 2),
    ("force_error_true_max_N", "true F err max [N]", 1),
    ("force_error_max_N", "filtered F err max [N]", 1),
    ("contact_force_min_grinding_N", "min force [N]", 1),
    ("path_error_max_mm", "path err max [mm]", 1),
    ("cop_median_offset_mm", "CoP median [mm]", 1),
    ("cop_max_offset_mm", "CoP max [mm]", 1),
    ("zmp_ft_inside_fraction", "F/T ZMP inside", 3),
    ("safety_stop", "would trip", None),
)
# The metrics the summary compares, with the sense of "better".
SUMMARY = (("contact_speed_mm_s", "contact speed", "mm/s", "lower"),
           ("impact_excess_N", "impact excess", "N", "lower"),
           ("force_error_ramp_max_N", "ramp error", "N", "lower"),
           ("force_error_true_max_N", "true force error max", "N", "lower"),
           ("path_error_max_mm", "path error max", "mm", "lower"),
           ("cop_median_offset_mm", "CoP median offset", "mm", "lower"))


def _FieldValue(scenario, dotted: str):
    value = scenario
    for part in dotted.split("."):
        value = getattr(value, part)
    return value


def _Text(value) -> str:
    return str(value).lower() if isinstance(value, bool) else str(value)


def RowSets(on: set[str]) -> list[str]:
    """``--set`` overrides for a row with the additions ``on`` (by name) and the others off."""
    default, printed = LoadScenario(name=DEFAULT), LoadScenario(name=AS_PRINTED)
    values = {}
    for a in ADDITIONS:
        for i, f in enumerate(a.fields):
            if a.name not in on:
                values[f] = _Text(_FieldValue(printed, f))
            else:
                values[f] = a.on[i] if a.on else _Text(_FieldValue(default, f))
    return [*(f"{f}={values[f]}" for f in sorted(values)), RECORD_ONLY]


def _Requirements(name: str) -> set[str]:
    """The additions ``name`` needs, recursively (``name`` excluded)."""
    by = {a.name: a for a in ADDITIONS}
    out, todo = set(), list(by[name].requires)
    while todo:
        n = todo.pop()
        if n not in out:
            out.add(n)
            todo += by[n].requires
    return out


def _Dependants(name: str) -> set[str]:
    """The additions that need ``name``, recursively (``name`` excluded)."""
    return {a.name for a in ADDITIONS if name in _Requirements(a.name)}


def AloneLabel(name: str) -> str:
    """The row of the paper's law with addition ``name`` (and what it needs) on."""
    needs = sorted(_Requirements(name))
    return f"+ {name}" + (f" (with {', '.join(needs)})" if needs else "")


def WithoutLabel(name: str) -> str:
    """The row of the default less addition ``name`` (and what needs it)."""
    dependants = sorted(_Dependants(name))
    return f"default - {name}" + (f" (and {', '.join(dependants)})" if dependants else "")


def WithLabel(name: str) -> str:
    """The row of the default plus addition ``name``, one the default leaves off."""
    return f"default + {name}"


def ChangedLabel(name: str) -> str:
    """The row that changes the default by addition ``name``: less it, or plus it."""
    return WithoutLabel(name) if name in IN_DEFAULT else WithLabel(name)


def AblationRows() -> list[tuple[str, set[str]]]:
    """(label, additions on) of every row, in the table's order."""
    default = set(IN_DEFAULT)
    rows = [("as printed", set())]
    rows += [(AloneLabel(a.name), {a.name} | _Requirements(a.name)) for a in ADDITIONS]
    rows += [("default", default)]
    rows += [(WithoutLabel(a.name), default - {a.name} - _Dependants(a.name))
             for a in ADDITIONS if a.in_default]
    rows += [(WithLabel(a.name), default | {a.name} | _Requirements(a.name))
             for a in ADDITIONS if not a.in_default]
    return rows


def RunAblation(out_dir: Path, scenarios=("Paper", "Short"), workers: int | None = None,
                scheduler: str | None = None, echo=print) -> dict:
    """Runs every row on every scenario, and the UnknownTilt rows; returns the results."""
    results: dict = {"additions": [a.__dict__ | {"fields": list(a.fields)} for a in ADDITIONS],
                     "scenarios": {}}
    rows = AblationRows()
    for name in scenarios:
        points = [SweepPoint(f"{name}-{i:02d}", RowSets(on), {"row": label})
                  for i, (label, on) in enumerate(rows)]
        ran = RunPoints(points, Path(out_dir) / name, scenario_name=name,
                        common_sets=["camera.enabled=false"], workers=workers,
                        scheduler=scheduler, echo=echo)
        results["scenarios"][name] = ran
    tilt = [("as printed", RowSets(set())), ("default", RowSets(set(IN_DEFAULT))),
            ("default, stiff wrist (k_i = 200 N.m/rad)",
             [*RowSets(set(IN_DEFAULT)), "gains.k_i_Nm_per_rad=200"])]
    points = [SweepPoint(f"UnknownTilt-{i:02d}", sets, {"row": label})
              for i, (label, sets) in enumerate(tilt)]
    results["unknown_tilt"] = RunPoints(points, Path(out_dir) / "UnknownTilt",
                                        scenario_name="UnknownTilt",
                                        common_sets=["camera.enabled=false"], workers=workers,
                                        scheduler=scheduler, echo=echo)
    return results


def _Cell(value, digits) -> str:
    if digits is None:
        if value in (None, "", "None"):
            return "-"
        return str(value)
    x = Finite(value)
    return "-" if math.isnan(x) else f"{x:.{digits}f}"


def Table(rows: list[dict]) -> list[str]:
    """A markdown table of ablation rows."""
    out = ["| row | " + " | ".join(h for _, h, _ in COLUMNS) + " |",
           "|---|" + "---|" * len(COLUMNS)]
    for r in rows:
        out.append(f"| {r.get('row')} | " + " | ".join(_Cell(r.get(k), d) for k, _, d in COLUMNS)
                   + " |")
    return out


def _Delta(a: dict, b: dict, key: str) -> float:
    return Finite(b.get(key)) - Finite(a.get(key))


def Effects(rows: list[dict]) -> list[str]:
    """Per addition: what it changes alone (on the paper's law) and in the default.

    "Alone" compares the row ``AloneLabel`` with the paper's law; "removed"
    the row ``WithoutLabel`` with the default, or, for an addition the
    default leaves off, "added" the row ``WithLabel``. An addition that
    changes nothing either way is said so: it buys nothing here.
    """
    by = {r.get("row"): r for r in rows}
    printed, default = by.get("as printed", {}), by.get("default", {})
    lines = []
    for a in ADDITIONS:
        alone, changed = by.get(AloneLabel(a.name), {}), by.get(ChangedLabel(a.name), {})
        parts, moved = [], False
        for key, label, unit, _ in SUMMARY:
            d_alone = _Delta(printed, alone, key)
            d_changed = _Delta(default, changed, key)
            if math.isnan(d_alone) and math.isnan(d_changed):
                continue
            moved |= any(abs(d) >= 0.05 for d in (d_alone, d_changed) if not math.isnan(d))
            parts.append(f"{label} {d_alone:+.1f} {unit} alone, {d_changed:+.1f} {unit} "
                         + ("when removed" if a.in_default else "added to the default"))
        done = (f"; completes alone: {_Cell(alone.get('completed'), None)}, "
                + ("without it" if a.in_default else "with it in the default")
                + f": {_Cell(changed.get('completed'), None)}")
        nothing = ("" if moved else " Alone or " + ("removed" if a.in_default else "added")
                   + " it changes none of these metrics: here it buys nothing measurable.")
        lines.append(f"- **{a.name}** ({a.what}): " + "; ".join(parts) + done + "." + nothing)
    return lines


def AblationMarkdown(results: dict, command: str) -> str:
    """The ablation's report (benchmarks/ablation.md)."""
    out = ["# Ablation: the paper's controller as printed, and what each addition buys", "",
           f"Generated by `{command}` (grinding.evaluation.ablation). Each row is one run with "
           "the safety supervisor recording only; `would trip` is its first trip. The paper's "
           "law as printed is `PaperAsPrinted` (models/scenarios); an addition is named by its "
           "switch:", ""]
    for a in ADDITIONS:
        needs = (f"; needs {', '.join(f'`{n}`' for n in a.requires)}, on with it alone and "
                 "removed with it" if a.requires else "")
        off = ("" if a.in_default else "; the default leaves it off: on is "
               + ", ".join(f"`{f}={v}`" for f, v in zip(a.fields, a.on, strict=True)))
        out.append(f"- `{a.name}` ({', '.join(f'`{f}`' for f in a.fields)}{needs}{off}): "
                   f"{a.what}.")
    out += ["", "Metrics (grinding.evaluation.metrics.ComputeMetrics): the contact speed "
            "is the disc's speed along the wall's normal as it first touches, the impact excess "
            "the largest true force less F_d within 0.1 s of that touch (ImpactMetrics; "
            "benchmarks/impact.md holds the fair touch-down study over speeds and seeds); the "
            "touch-down window runs from the first contact to t_impact + w, the grinding window "
            "from t_impact + w to the path's end (the filtered-force error from 0.5 s later); "
            "`CoP` is the centre of pressure of the contact's wrench, off the disc's centre; `F/T "
            "ZMP inside` is the share of grinding samples whose zero-moment point from the F/T "
            "wrench lies inside the disc (the paper's figure). A contact-wrench centre of pressure "
            "lies inside the contact patch by construction, so its offset, not an inside share, "
            "says how near the rim the disc rides.", ""]
    for name, rows in results["scenarios"].items():
        out += [f"## {name}", "", *Table(rows), "", "What each addition does here:", "",
                *Effects(rows), ""]
    out += ["## UnknownTilt: a wall the controller does not know exactly", "",
            "The real wall is pitched 3 degrees; the controller is told it is flat (its force "
            "direction, wrist setpoints and D_wall are the flat wall's). The compliant wrist "
            "(k_i = 10 N.m/rad) lets the contact turn the disc onto the real wall; a stiff one "
            "holds it at the told angle and the pressure gathers on one side. The disc's "
            "centre moves with the turn, by the lever from the wrist centre (0.29 m) times the "
            "angle, which the path error (measured on the told wall) shows.", "",
            *Table(results["unknown_tilt"]), ""]
    return "\n".join(out)


def WriteAblation(results: dict, out_dir: Path, command: str) -> None:
    """Writes ablation.md and ablation.json into ``out_dir``, each atomically."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    WriteStrictJson(out_dir / "ablation.json", results)
    WriteText(out_dir / "ablation.md", AblationMarkdown(results, command))
