"""grinding.evaluation.contact_quality: the contact-quality sweep's runs and measures."""

import math

import numpy as np

from conftest import quiet_scenario
from grinding.config import LoadScenario
from grinding.control.trajectory import ApproachDepth, BrakingDistance
from grinding.evaluation.contact_quality import ContactQuality, SweepOverrides


def _log(F, t):
    n = t.size
    return {"t": t, "F_contact": F, "S_f": np.r_[np.zeros(n // 2), np.ones(n - n // 2)]}


def test_sweep_reaches_the_wall_at_speed():
    s = quiet_scenario(name="Short")
    for v in (0.005, 0.1):
        over = dict(o.split("=") for o in SweepOverrides(s, v))
        swept = LoadScenario(name="Short", overrides=[f"{k}={x}" for k, x in over.items()])
        depth = ApproachDepth(swept.task)
        assert depth >= BrakingDistance(v, 0.1, 1.0) + 0.002 - 1e-12
        assert depth >= s.task.force_N / s.baselines.impedance_stiffness_N_per_m
        assert float(over["task.approach_speed_m_per_s"]) == v


def test_contact_quality_settling_and_the_runs_metrics():
    s = quiet_scenario(name="Short")
    t = np.arange(0.0, 4.0, 0.002)
    F = np.where(t < 1.0, 0.0, 80.0)
    F[(t >= 1.0) & (t < 1.5)] = 40.0  # out of the 2 N band until 1.5 s
    F[(t >= 2.0) & (t < 2.1)] = 83.0  # and again until 2.1 s
    q = ContactQuality({"impact_excess_N": 3.0, "contact_speed_mm_s": 20.0, "completed": True,
                        "grinding_start_s": 3.0}, _log(F, t), s.task.force_N)
    assert math.isclose(q["settling_time_s"], 2.1 - 1.0, abs_tol=1e-9)
    assert q["contact_speed_mm_s"] == 20.0 and q["impact_excess_N"] == 3.0  # the run's
    assert q["S_f_max_step"] == 1.0
    # Out of the band at the end of the window: not settled.
    F[t > 2.5] = 70.0
    q = ContactQuality({"grinding_start_s": 3.0}, _log(F, t), s.task.force_N)
    assert math.isnan(q["settling_time_s"])
    # No contact at all.
    q = ContactQuality({"grinding_start_s": 3.0}, _log(np.zeros(t.size), t), s.task.force_N)
    assert math.isnan(q["settling_time_s"])


def test_the_quality_table_has_a_column_each_and_a_row_per_run():
    from grinding.evaluation.contact_quality import COLUMNS, QualityMarkdown

    rows = [{"variant": "smooth", "approach_speed_mm_s": 20.0, "impact_excess_N": 3.25,
             "settling_time_s": math.nan, "completed": True}]
    header, rule, row = QualityMarkdown(rows)
    assert header.count("|") == rule.count("|") == row.count("|") == len(COLUMNS) + 1
    cells = [c.strip() for c in row.strip("|").split("|")]
    values = dict(zip([key for key, _, _ in COLUMNS], cells, strict=True))
    assert values["variant"] == "smooth" and values["approach_speed_mm_s"] == "20"
    assert values["impact_excess_N"] == "3.2" and values["settling_time_s"] == "—"
    assert values["completed"] == "yes" and values["safety_stop"] == "—"
