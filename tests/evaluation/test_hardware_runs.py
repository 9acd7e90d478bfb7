"""grinding.evaluation.hardware_runs: the hardware path's metrics (its runs: tests/diagrams/
test_hardware_loopback.py and test_lcm_station.py)."""

import json
import math

import numpy as np
import pytest

from grinding.evaluation.hardware_runs import (
    COMPARED,
    CompareMetrics,
    LatencyMetrics,
    WriteMetrics,
)
from grinding.hardware.latency import LatencyHistogram


def _Metrics(value=10.0):
    return {key: value for key in COMPARED}


def test_compare_metrics_holds_relative_ones_to_10_percent_and_forces_to_1_N():
    direct = _Metrics()
    assert all(ok for _, _, ok in CompareMetrics(direct, _Metrics(10.9)).values())
    # 12 % off the relative ones, 0.9 N off the forces: only the relative ones fail.
    loopback = {k: 11.2 if how == "rel" else 10.9 for k, how in COMPARED.items()}
    table = CompareMetrics(direct, loopback)
    assert {k for k, (_, _, ok) in table.items() if not ok} == \
        {k for k, how in COMPARED.items() if how == "rel"}
    table = CompareMetrics(direct, dict(direct, force_error_max_N=12.0))
    assert [k for k, (_, _, ok) in table.items() if not ok] == ["force_error_max_N"]
    assert table["force_error_max_N"] == (10.0, 12.0, False)


def test_a_metric_missing_on_one_side_only_fails_and_on_both_passes():
    direct = dict(_Metrics(), impact_time_s=math.nan)
    assert CompareMetrics(direct, direct)["impact_time_s"][2]
    assert not CompareMetrics(direct, _Metrics())["impact_time_s"][2]
    loopback = _Metrics()
    del loopback["path_error_max_mm"]
    assert not CompareMetrics(_Metrics(), loopback)["path_error_max_mm"][2]


def test_latency_metrics_name_each_histograms_quantiles():
    fast, slow = LatencyHistogram(), LatencyHistogram()
    for x in np.linspace(1e-4, 2e-4, 101):
        fast.Add(float(x))
    slow.Add(0.01)
    out = LatencyMetrics([("reply", fast), ("command", slow)])
    assert set(out) == {f"{k}_{q}_s" for k in ("reply", "command") for q in ("p50", "p99", "max")}
    assert out["reply_max_s"] == pytest.approx(2e-4, rel=0.05)
    assert out["reply_p50_s"] == pytest.approx(1.5e-4, rel=0.1)
    assert out["command_max_s"] == pytest.approx(0.01, rel=0.05)


def test_metrics_alone_are_strict_json(tmp_path):
    WriteMetrics(tmp_path / "run", {"completed": False, "x": math.nan})
    assert json.loads((tmp_path / "run" / "metrics.json").read_text()) == {
        "completed": False, "x": None}
