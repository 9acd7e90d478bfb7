"""The ablation's rows and its report: what each addition buys, said from the numbers."""

from grinding.config import LoadScenario
from grinding.evaluation.ablation import (
    ADDITIONS,
    IN_DEFAULT,
    AblationRows,
    AloneLabel,
    Effects,
    RowSets,
    WithLabel,
    WithoutLabel,
)


def _Sets(on):
    return dict(s.split("=", 1) for s in RowSets(on))


def test_the_rows_are_the_paper_each_addition_the_default_less_or_plus_each():
    rows = dict(AblationRows())
    every = set(IN_DEFAULT)
    optional = {a.name for a in ADDITIONS} - every
    # The default leaves the wrist-moment compensation off (it rings): its
    # row adds it to the default, where the others' rows remove each.
    assert optional == {"moment_compensation"}
    assert rows["as printed"] == set() and rows["default"] == every
    assert len(rows) == 2 + 2 * len(ADDITIONS)
    assert rows[WithLabel("moment_compensation")] == every | {"moment_compensation"}
    assert WithoutLabel("moment_compensation") not in rows
    # Approach braking is D_f applied before contact: alone it comes with the
    # damping, and removing the damping from the default removes it too
    # (else "default - force_damping" would still damp: a row that cannot differ).
    assert rows[AloneLabel("approach_braking")] == {"approach_braking", "force_damping"}
    # (The approach schedule creeps on both: it goes with them.)
    assert rows[WithoutLabel("force_damping")] == every - {"force_damping", "approach_braking",
                                                           "approach_schedule"}
    assert rows[WithoutLabel("approach_braking")] == every - {"approach_braking",
                                                              "approach_schedule"}
    # The approach schedule creeps on the damping and ramps from the contact: alone it
    # comes with them, and removing any of them from the default removes it too (its
    # validation refuses it without them).
    assert rows[AloneLabel("approach_schedule")] == {
        "approach_schedule", "approach_braking", "force_damping", "ramp_from_contact"}
    assert "approach_schedule" not in rows[WithoutLabel("ramp_from_contact")]
    assert rows[AloneLabel("wrist_lead")] == {"wrist_lead", "wrist_tracking"}
    # Every row is a scenario that loads.
    for on in rows.values():
        LoadScenario(name="Short", overrides=RowSets(on))


def test_a_row_sets_the_paper_or_the_default_value_of_each_switch():
    default, printed = LoadScenario(name="Paper"), LoadScenario(name="PaperAsPrinted")
    off, on = _Sets(set()), _Sets({a.name for a in ADDITIONS})
    assert off["gains.wrist_moment_compensation"] == "false"
    assert on["gains.wrist_moment_compensation"] == "true"  # its own on value
    assert not default.gains.wrist_moment_compensation
    assert _Sets(set(IN_DEFAULT))["gains.wrist_moment_compensation"] == "false"
    assert float(off["gains.force_damping_Ns_per_m"]) == printed.gains.force_damping_Ns_per_m == 0
    assert float(on["gains.force_damping_Ns_per_m"]) == default.gains.force_damping_Ns_per_m > 0
    assert off["gains.force_feedback"] == "eq7" and on["gains.force_feedback"] == "matched"
    assert off["safety.enabled"] == on["safety.enabled"] == "false"  # recording only
    without_damping = _Sets(dict(AblationRows())[WithoutLabel("force_damping")])
    assert float(without_damping["gains.force_damping_Ns_per_m"]) == 0.0
    # Every addition's switches differ between the two scenarios: each row can differ.
    for a in ADDITIONS:
        assert any(off[f] != on[f] for f in a.fields), a.name


def test_the_report_says_when_an_addition_buys_nothing():
    base = {"contact_speed_mm_s": 15.0, "impact_excess_N": 24.0,
            "force_error_ramp_max_N": 25.0, "force_error_true_max_N": 4.0,
            "path_error_max_mm": 3.0, "cop_median_offset_mm": 30.0, "completed": True}
    rows = [{"row": "as printed", **base}, {"row": "default", **base,
                                            "impact_excess_N": 20.0}]
    for a in ADDITIONS:
        rows.append({"row": AloneLabel(a.name), **base})
        rows.append({"row": WithoutLabel(a.name) if a.in_default else WithLabel(a.name),
                     **base, "impact_excess_N": 20.0})
    # matched_feedback alone lowers the excess by 4 N; removed from the default it adds 4 N.
    rows[[r["row"] for r in rows].index(AloneLabel("matched_feedback"))]["impact_excess_N"] = 20.0
    rows[[r["row"] for r in rows].index(WithoutLabel("matched_feedback"))][
        "impact_excess_N"] = 24.0
    lines = {line.split("**")[1]: line for line in Effects(rows)}
    assert "impact excess -4.0 N alone, +4.0 N when removed" in lines["matched_feedback"]
    assert "buys nothing measurable" not in lines["matched_feedback"]
    assert "buys nothing measurable" in lines["contact_latch"]
    # One the default leaves off is measured added to it.
    rows[[r["row"] for r in rows].index(WithLabel("moment_compensation"))][
        "cop_median_offset_mm"] = 25.0
    lines = {line.split("**")[1]: line for line in Effects(rows)}
    assert ("CoP median offset +0.0 mm alone, -5.0 mm added to the default"
            in lines["moment_compensation"])
    assert "with it in the default: True" in lines["moment_compensation"]
