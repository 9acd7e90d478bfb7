"""grinding-faults (grinding.apps.faults): the fault matrix's command line, each row in its
own process."""

import json
import signal
import subprocess
import sys

import numpy as np
import pytest

from conftest import Alive, WaitFor
from grinding.apps.faults import main as faults_main
from grinding.cell.faults import (
    ParseFault,
)
from grinding.config import LoadScenario
from grinding.config.outputs import HolderPid
from grinding.evaluation.fault_matrix import (
    Markdown,
    RowFromRun,
    Verdicts,
)

FAULT_AT = 2.8  # the --quick matrix's fault start (grinding.evaluation.fault_matrix)


@pytest.mark.slow
def test_grinding_faults_quick_row_survives_a_nan_and_writes_its_table(tmp_path):
    """grinding-faults --quick: one row through grinding-sim, in its own process."""
    report = tmp_path / "report" / "faults.md"
    code = faults_main(["--quick", "--only", "measurement_nan", "--runs",
                        str(tmp_path / "runs"), "--out", str(report.parent)])
    assert code == 0
    out = tmp_path / "runs" / "measurement_nan"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["safety_stop"] == "non_finite" and metrics["completed"] is False
    assert metrics["safety_trip_time_s"] == pytest.approx(FAULT_AT)
    assert metrics["commands_finite"] is True
    assert metrics["faults"] == [ParseFault(f"measurement_nan:start_s={FAULT_AT}").Describe()]
    log = np.load(out / "log.npz")
    assert log["t"][-1] == pytest.approx(FAULT_AT + 0.5, abs=0.26)
    assert len(list(out.glob("fig*.png"))) == 10  # Figs. 3-12
    table = report.read_text()
    assert "| `measurement_nan` |" in table and "non_finite -> hold" in table
    rows = json.loads(report.with_suffix(".json").read_text())["rows"]
    assert rows[0]["safe_latency_periods"] == 0 and rows[0]["log_written"]
    assert all(ok for _, ok in Verdicts(rows))
    # The row and the table, from the run's own files.
    s = LoadScenario(name="Short")
    row = RowFromRun("measurement_nan", f"measurement_nan:start_s={FAULT_AT}", out, 1, 1.0, s)
    assert row["trip_after_onset_ms"] == pytest.approx(0.0, abs=1e-6)
    assert "measurement_nan" in Markdown([row], "Short", [], "test")


def test_grinding_faults_rejects_unknown_rows(capsys):
    with pytest.raises(SystemExit) as info:
        faults_main(["--only", "gremlins"])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "gremlins" in err[0]


@pytest.mark.slow
def test_a_killed_fault_matrix_ends_its_running_row(tmp_path):
    """SIGTERM to grinding-faults used to orphan the row's grinding-sim, which went on."""
    runs, report = tmp_path / "runs", tmp_path / "report"
    faults = subprocess.Popen([sys.executable, "-m", "grinding.apps.faults", "--quick", "--only",
                               "none", "--runs", str(runs), "--out", str(report)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        run = WaitFor(lambda: HolderPid(runs / "none") or faults.poll() is not None,
                      "the row's run to hold its folder")
        assert faults.poll() is None
    finally:
        faults.send_signal(signal.SIGTERM)
        _, err = faults.communicate(timeout=600)
    assert faults.returncode == 143, err
    assert not Alive(run)  # ended with the matrix, not after it
    assert err.strip().splitlines()[-1] == "grinding-faults: interrupted (SIGTERM)"
    assert not (report / "faults.md").exists()
