"""The fair impact study (grinding.evaluation.impact_study): its bookkeeping, and the default
transition on a reduced grid held to the study's targets, where the hard switch fails them."""

import json
import math

import pytest

from grinding.apps.sim import main
from grinding.config import LoadScenario
from grinding.evaluation.impact_study import (
    DEFAULT_ROW,
    ROWS,
    TARGETS,
    Claim,
    Comparison,
    FinishedRows,
    ImpactMarkdown,
    ImpactPoints,
    Summarize,
    TargetResults,
)
from grinding.evaluation.run import RunScenario


def _Run(row, controller, speed, noise, seed, **metrics):
    return {"point": f"{row}-{controller}-{speed}-{noise}-{seed}", "row": row,
            "controller": controller, "approach_speed_mm_s": speed, "noise_mm": noise,
            "seed": seed, "error": None, **metrics}


def test_the_cells_pair_each_smooth_run_with_the_hard_switchs_of_its_seed():
    runs = []
    for seed in (0, 1):
        runs.append(_Run(DEFAULT_ROW, "smooth", 15.0, 1.0, seed, contact_speed_mm_s=2.0 + seed,
                         impact_excess_N=0.5, impact_impulse_Ns=0.001,
                         touchdown_contact_losses=0, ramp_lead_s=-0.05,
                         first_contact_time_s=6.0 + 0.2 * seed))
        runs.append(_Run(DEFAULT_ROW, "hard-switch", 15.0, 1.0, seed, contact_speed_mm_s=15.0,
                         impact_excess_N=17.0 + seed, impact_impulse_Ns=0.5,
                         touchdown_contact_losses=1, ramp_lead_s=-0.03,
                         first_contact_time_s=5.5))
    results = Summarize(runs, ROWS)
    smooth = next(c for c in results["cells"] if c["controller"] == "smooth")
    assert smooth["contact_speed_mm_s"] == {"mean": 2.5, "sd": 0.5, "worst": 3.0, "n": 2,
                                            "missing": 0}
    # The extra approach time, seed by seed: 0.5 and 0.7 s.
    assert smooth["extra_approach_s"]["worst"] == pytest.approx(0.7)
    assert smooth["extra_approach_s"]["mean"] == pytest.approx(0.6)
    (row,) = Comparison(results["cells"])
    assert row["softer"] == "smooth" and row["excess_reduction_N"] == pytest.approx(17.5)
    met = {t["key"]: t["met"] for t in results["targets"]}
    assert met == {"contact_speed_mm_s": True, "impact_excess_N": True,
                   "touchdown_contact_losses": True, "extra_approach_s": True}
    # One seed past a bound fails the target: the worst seed decides.
    runs[2]["contact_speed_mm_s"] = 3.2
    assert not next(t for t in TargetResults(runs) if t["key"] == "contact_speed_mm_s")["met"]
    # A run that did not run fails every target it has no value for.
    runs.append(_Run(DEFAULT_ROW, "smooth", 100.0, 1.0, 0, error="exit code -9"))
    assert not all(t["met"] for t in TargetResults(runs))
    text = ImpactMarkdown(Summarize(runs, ROWS), "grinding-bench --impact")
    assert "| default | 15 | 1 |" in text and "failed to run" in text


def _Pair(row, speed, smooth_excess, hard_excess, seed=0):
    common = dict(contact_speed_mm_s=2.0, impact_impulse_Ns=0.0, touchdown_contact_losses=0,
                  ramp_lead_s=0.0)
    return [_Run(row, "smooth", speed, 1.0, seed, impact_excess_N=smooth_excess,
                 first_contact_time_s=6.5, **common),
            _Run(row, "hard-switch", speed, 1.0, seed, impact_excess_N=hard_excess,
                 first_contact_time_s=6.0, **common)]


def test_the_claim_says_what_the_numbers_say():
    printed = ROWS[0].label
    runs = [*_Pair(printed, 15.0, 25.5, 10.4), *_Pair(printed, 50.0, 30.0, 40.0),
            *_Pair(DEFAULT_ROW, 15.0, 0.4, 17.0), *_Pair(DEFAULT_ROW, 50.0, -0.02, 60.0)]
    text = Claim(Summarize(runs, ROWS))
    assert "harder than the hard switch in 1 of 2 cells" in text
    assert "by up to 15.1 N (an excess over F_d of 25.5 N against 10.4 N at 15 mm/s" in text
    assert "0.4 N over F_d at most" in text and "the hard switch's 60.0 N at 50 mm/s" in text
    assert "0.50 s of approach time" in text and "Every target of the default is met" in text
    # What the rows share and where their ramps start: as printed, each controller's own
    # S_f reaching 1 (not a shared trigger); the default's, the felt contact for both.
    assert "same trigger" not in text
    assert "As printed (`PaperAsPrinted`), each ramps from its own S_f reaching 1" in text
    assert "ramps F_d from the felt contact, as the hard switch does" in text
    # A default that misses a bound says which.
    runs[4]["impact_excess_N"] = 2.5
    assert "Not every target of the default is met: excess over F_d" in Claim(
        Summarize(runs, ROWS))


def test_a_resumed_study_reuses_only_the_runs_with_the_same_settings(tmp_path):
    from grinding.evaluation.studies import WriteResultsCsv

    points = [p for _, p in ImpactPoints(ROWS[2:], (15.0,), (1.0,), (0, 1), ("smooth",))]
    rows = [{"point": p.name, "settings": "; ".join(p.sets), "exit_code": 1, "error": ""}
            for p in points]
    rows[1]["settings"] += "; task.force_N=60"  # another study's run of that name
    WriteResultsCsv(tmp_path / "results.csv", rows)
    assert set(FinishedRows(tmp_path, points)) == {points[0].name}
    rows[1] = {**rows[0], "point": points[1].name, "settings": "; ".join(points[1].sets),
               "exit_code": -1, "error": "worker lost"}  # failed to run: runs again
    WriteResultsCsv(tmp_path / "results.csv", rows)
    assert set(FinishedRows(tmp_path, points)) == {points[0].name}


def test_the_grid_shares_everything_but_the_transition():
    points = ImpactPoints(speeds_mm_s=(15.0,), noises_mm=(1.0,), seeds=(3,))
    assert len(points) == len(ROWS) * 2
    for row in ROWS:
        smooth, hard = (p for r, p in points if r is row)
        assert (smooth.controller, hard.controller) == ("smooth", "hard-switch")
        # The same path, speed, noise, seed and run length for both.
        assert smooth.sets == hard.sets and smooth.duration_s == hard.duration_s
        scenario = LoadScenario(name=row.scenario, overrides=smooth.sets)
        assert scenario.seed == 3 and scenario.control.distance_noise_std_m == 0.001
        assert scenario.task.waypoints_m == [[-0.06, 0.0], [-0.03, 0.0]]
        assert not scenario.safety.enabled  # recorded, never cut short


def _Metrics(point):
    from grinding.config import LoadScenario as Load

    scenario = Load(name="Short", overrides=point.sets)
    metrics, _ = RunScenario(scenario, replay=False, figures=False, progress=False,
                             duration_s=point.duration_s, controller=point.controller)
    return metrics


@pytest.mark.slow
def test_the_default_keeps_the_targets_on_a_reduced_grid_the_hard_switch_fails():
    """2 speeds x 3 seeds x both noises of the default row, against the hard switch."""
    default = next(r for r in ROWS if r.label == DEFAULT_ROW)
    runs = []
    for _, point in ImpactPoints(rows=(default,), speeds_mm_s=(15.0, 100.0),
                                 noises_mm=(0.2, 1.0), seeds=(0, 1, 2)):
        if point.controller == "hard-switch" and (point.values["seed"] != 0
                                                  or point.values["noise_mm"] != 1.0):
            continue  # its approach ignores D_wall: one run per speed gives its time
        runs.append({**point.values, "point": point.name, "error": None,
                     **_Metrics(point)})
    # The hard switch's time stands for every seed and noise of its speed.
    for r in [r for r in runs if r["controller"] == "hard-switch"]:
        for seed in (0, 1, 2):
            for noise in (0.2, 1.0):
                if (seed, noise) != (0, 1.0):
                    runs.append({**r, "seed": seed, "noise_mm": noise})
    results = Summarize(runs, (default,))
    for t in results["targets"]:
        assert t["met"], t
        assert t["runs"] == 12
    hard = [r for r in runs if r["controller"] == "hard-switch" and r["seed"] == 0]
    for r in hard:  # the same bounds fail the hard switch: they can fail
        assert r["contact_speed_mm_s"] > 0.8 * r["approach_speed_mm_s"]
        assert r["impact_excess_N"] > 2.0 * next(t.goal for t in TARGETS
                                                 if t.key == "impact_excess_N")


@pytest.mark.slow
def test_the_landed_run_touches_down_softly_at_50_mm_per_s(tmp_path):
    """The issue's run: Short at 50 mm/s with 1 mm of D_wall noise, smooth and hard switch."""
    sets = ["--set", "task.approach_speed_m_per_s=0.05", "--set",
            "control.distance_noise_std_m=0.001"]
    read = {}
    for controller in ("smooth", "hard-switch"):
        out = tmp_path / controller
        code = main(["--scenario-name", "Short", *sets, "--controller", controller,
                     "--out", str(out), "--quiet", "--no-replay", "--no-figures"])
        assert code in (0, 1)
        read[controller] = json.loads((out / "metrics.json").read_text())
    smooth, hard = read["smooth"], read["hard-switch"]
    assert smooth["completed"] and smooth["contact_speed_mm_s"] <= 3.0
    assert smooth["impact_excess_N"] <= 2.0 and smooth["touchdown_contact_losses"] == 0
    assert hard["contact_speed_mm_s"] == pytest.approx(50.0, rel=0.1)
    assert math.isfinite(hard["impact_excess_N"]) and hard["impact_excess_N"] > 10.0


@pytest.mark.slow
def test_a_wall_pitched_3_deg_off_is_touched_as_softly():
    """UnknownTilt: the rim meets the real wall first, 3.3 mm before the told face; the
    approach creeps from its 4 mm creep distance and keeps the same targets."""
    from grinding.control.trajectory import MakePath

    scenario = LoadScenario(name="UnknownTilt", overrides=["camera.enabled=false"])
    end = MakePath(scenario).segment_start_times[1]  # the touch-down and the dwell
    m, _ = RunScenario(scenario, replay=False, figures=False, progress=False, duration_s=end)
    assert m["contact_speed_mm_s"] <= 3.0 and m["impact_excess_N"] <= 2.0
    assert m["touchdown_contact_losses"] == 0 and m["safety_stop"] is None
    # The told wall's creep distance would not do: the rim touches at the path's speed.
    short = LoadScenario(name="UnknownTilt", overrides=["camera.enabled=false",
                                                        "transition.creep_distance_m=0.001"])
    m, _ = RunScenario(short, replay=False, figures=False, progress=False, duration_s=end)
    assert m["contact_speed_mm_s"] > 10.0
