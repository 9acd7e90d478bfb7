"""grinding.evaluation.fault_matrix: the fault matrix's measures, rows and verdicts."""

import math

import numpy as np
import pytest

from grinding.cell.faults import (
    FAULT_KINDS,
)
from grinding.evaluation.fault_matrix import (
    LongestAbove,
    QuickMatrix,
    SafeLatency,
    Verdicts,
)


def test_longest_above_and_safe_latency():
    t = np.arange(10) * 0.002
    x = np.array([0, 130, 130, 0, 130, 130, 130, 0, 0, 0.0])
    assert LongestAbove(t, x, 120.0, 0.002) == pytest.approx(0.006)
    tau = np.ones((10, 7))
    tau[5:] = 0.0
    # Tripped at t_3: the update at t_3 shows in the sample at t_4; here at t_5.
    assert SafeLatency({"t": t, "tau_cmd": tau}, t[3], 0.002) == 1
    assert math.isnan(SafeLatency({"t": t, "tau_cmd": tau}, math.nan, 0.002))


def test_the_quick_matrix_starts_its_faults_at_2_8_s_without_camera_rows():
    from grinding.evaluation.fault_matrix import MATRIX

    labels = [label for label, *_ in MATRIX]
    name, overrides, rows = QuickMatrix(labels)
    assert name == "Short" and "task.start_distance_m=0.01" in overrides
    assert rows and all(distance != "camera" for *_, distance in rows)
    for label, spec, duration, _ in rows:
        assert duration == 3.6
        if spec and "start_s" in FAULT_KINDS[spec.split(":")[0]].defaults:
            assert spec.endswith(":start_s=2.8"), label
    assert QuickMatrix(labels[:1])[2] == tuple(r for r in rows if r[0] == labels[0])


def _Row(**changes):
    row = {"above_limit_ms": 0.0, "safe_latency_periods": 1.0, "commands_finite": True,
           "metrics_written": True, "log_written": True}
    row.update(changes)
    return row


@pytest.mark.parametrize("changes, failed", [
    ({}, None), ({"above_limit_ms": 1e6}, 0), ({"above_limit_ms": math.nan}, 0),
    ({"commands_finite": False}, 1), ({"safe_latency_periods": 1e6}, 2),
    ({"safe_latency_periods": math.nan}, None),  # no trip: no latency to hold
    ({"log_written": False}, 3)])
def test_each_verdict_fails_on_its_own_column(changes, failed):

    verdicts = Verdicts([_Row(), _Row(**changes)])
    assert len(verdicts) == 4
    assert [i for i, (_, met) in enumerate(verdicts) if not met] == \
        ([] if failed is None else [failed])
