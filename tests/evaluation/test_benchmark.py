"""``grinding-bench``: its helpers, and that ``--quick`` runs and writes a well-formed table.

The benchmark's figures are printed and recorded, never asserted: these tests
check the measuring, not the speed.
"""

import json
import math

import numpy as np
import pytest

from grinding.apps.bench import main
from grinding.control.trajectory import BrakingDistance, SmoothTrapezoid
from grinding.evaluation.benchmark import OverheadRatio, Target, _Fastest
from grinding.evaluation.contact_quality import (
    COLUMNS,
    VARIANTS,
)


def test_fastest_keeps_the_fastest_run_and_every_factor():
    factors = iter([0.8, 1.3, 1.1])
    calls = []

    def measure():
        calls.append(1)
        return {"realtime_factor": next(factors), "run": len(calls)}

    best = _Fastest(measure, 3)
    assert len(calls) == 3 and best["run"] == 2
    assert best["realtime_factors_of_repeats"] == [0.8, 1.3, 1.1]
    assert _Fastest(lambda: {"realtime_factor": 0.5}, 0)["realtime_factors_of_repeats"] == [0.5]


@pytest.mark.parametrize("value, op, goal, met", [
    (2.0, ">=", 2, True), (1.99, ">=", 2, False), (250.0, "<=", 250, True),
    (250.1, "<=", 250, False), (math.nan, ">=", 1, False), (math.nan, "<=", 1, False)])
def test_target_is_met_at_its_bound_and_never_when_not_measured(value, op, goal, met):
    t = Target("x", value, op, goal)
    assert t.met is met
    row = t.Row()
    assert list(row) == ["target", "measured", "goal", "met"]
    assert row["goal"] == f"{op} {goal:g}" and row["met"] is met


def test_target_rejects_an_unknown_op():
    with pytest.raises(ValueError, match="op"):
        Target("x", 1.0, "<", 2.0)


def test_braking_distance_matches_the_profile():
    for v in (0.005, 0.015, 0.1):
        # Independently: integrate the profile's speed over its deceleration half.
        profile = SmoothTrapezoid(1.0, v, 0.1, 1.0)
        t = np.linspace(profile.duration - profile.accel_time, profile.duration, 20001)
        speed = np.array([profile.eval(x)[1] for x in t])
        assert math.isclose(BrakingDistance(v, 0.1, 1.0), np.trapezoid(speed, t), rel_tol=1e-4)








def test_overhead_ratio_weights_the_phases():
    full = {"sim_time_s": 30.0, "sim_time_s_free": 10.0, "sim_time_s_contact": 20.0,
            "realtime_factor": 0.5, "realtime_factor_free": 1.0, "realtime_factor_contact": 0.4,
            "realtime_factor_cpu": 0.5}
    free = {"realtime_factor": 5.0, "realtime_factor_cpu": 5.0}
    contact = {"realtime_factor": 1.0, "realtime_factor_cpu": 1.0}
    r = OverheadRatio(full, free, contact)
    # Physics alone on the same phases: 10 / 5 + 20 / 1 = 22 s of wall for 30 s.
    assert math.isclose(r["physics_realtime_factor_same_phases"], 30.0 / 22.0)
    assert math.isclose(r["overhead_ratio"], 0.5 * 22.0 / 30.0)
    assert math.isclose(r["overhead_ratio_contact"], 0.4)












@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    assert main(["--quick", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_quick_bench_writes_well_formed_results(quick):
    results = json.loads((quick / "results.json").read_text())  # strict JSON: no NaN
    rows = results["quality"]
    assert [r["variant"] for r in rows] == [label for label, _, _ in VARIANTS]
    for r in rows:
        for key, _, _ in COLUMNS:
            assert key in r, key
        assert r["completed"] in (True, False)
    assert {t["target"] for t in results["targets"]} and len(results["targets"]) == 7
    cost = results["cost"]
    for key in ("realtime_factor", "realtime_factor_free", "wall_time_s"):
        assert cost["default"][key] is None or cost["default"][key] > 0
    assert cost["physics_contact"]["contact_force_mean_N"] > 0.5 * 80.0  # it presses
    assert cost["physics_free"]["contact_force_mean_N"] < 0.5  # it does not
    ticks = cost["ticks"]
    assert ticks["controller"]["n"] > 0 and ticks["controller"]["p99_us"] >= \
        ticks["controller"]["p50_us"] > 0
    assert ticks["isolated"]["n"] > 0
    blocks = ticks["blocks_us_per_period"]
    assert {"controller:OperationalSpaceCombiner", "station:KukaJointImpedance"} <= set(blocks)
    assert set(ticks["blocks_calls_per_period"]) == set(blocks) == \
        set(ticks["blocks_p50_us_per_period"])
    hw = cost["hardware_1khz"]
    assert hw["cycles"] > 0 and hw["controller_tick_max_s"] >= hw["controller_tick_s"][1] > 0
    assert [c["distance"] for c in cost["camera"]] == ["geometric", "camera"]
    assert results["profile"]["by_cumulative_time"]
    assert png_is_small(quick / "impact_vs_speed.png")


def png_is_small(path):
    data = path.read_bytes()
    return data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) < 100_000


@pytest.mark.slow
def test_quick_bench_markdown_table(quick):
    text = (quick / "results.md").read_text()
    lines = text.splitlines()
    header = "| " + " | ".join(title for _, title, _ in COLUMNS) + " |"
    start = lines.index(header)
    assert set(lines[start + 1].replace("|", "")) == {"-"}
    body = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        body.append([c.strip() for c in line.strip("|").split("|")])
    assert [row[0] for row in body] == [label for label, _, _ in VARIANTS]
    for row in body:
        assert len(row) == len(COLUMNS)
        for cell, (_, _, digits) in zip(row, COLUMNS, strict=True):
            if digits is not None and cell != "—":
                float(cell)
    assert "impact_vs_speed.png" in text
    for section in ("## Targets", "## 1. Contact quality", "## 2. Cost",
                    "## 3. Where the time goes"):
        assert section in text


