"""grinding-sweep: a study's points on a Dask LocalCluster, one results.csv row each."""

import csv
import json
import logging
import os
import re
import signal
import socket
import subprocess
import sys
import warnings

import pytest

from conftest import Alive, ParentPid, WaitFor
from grinding.apps.sweep import main
from grinding.config import ScenarioError
from grinding.config.outputs import HolderPid
from grinding.evaluation.studies import (
    CloseClient,
    LoadSweepSpec,
    MakeClient,
    SpecHash,
    SpecPoints,
    SweepSpec,
)

SHORT = "scenario_name: Short\nset: ['camera.enabled=false']\nduration_s: 0.3\n"


def _Rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_a_two_point_grid_on_two_workers(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "grid:\n  task.force_N: [60, 80]\n")
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out), "--workers", "2"]) == 0
    rows = _Rows(out / "results.csv")
    assert [r["point"] for r in rows] == ["point-000", "point-001"]
    assert [r["task.force_N"] for r in rows] == ["60", "80"]
    for r in rows:
        # A 0.3 s run cannot finish the path: exit 1, with its metrics.
        assert r["exit_code"] == "1" and not r["error"]
        assert float(r["sim_time_s"]) == pytest.approx(0.3)
        for key in ("free_space_error_max_mm", "realtime_factor", "completed", "failure"):
            assert key in r
        assert (out / r["point"] / "metrics.json").is_file()
    assert (out / "spec.yaml").is_file()


def test_a_physics_refusal_is_a_row_with_its_error(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "points:\n  - ['task.force_N=70']\n  - ['wall.distance_m=1.6']\n")
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out), "--workers", "2"]) == 0
    good, bad = _Rows(out / "results.csv")
    assert good["exit_code"] == "1" and good["set"] == "task.force_N=70"
    assert bad["exit_code"] == "2" and bad["refusal"] == "path"
    assert "out of the arm's reach" in bad["error"]
    report = (out / "results.md").read_text()
    assert ("2 points: 1 meet every bound, 1 refused at load by the path's checks (reach, joint "
            "limits, torque, the wrist on a soft wall), 0 miss a bound or failed.") in report
    assert "refused at load: grinding-sim: error: scenario field 'task.waypoints_m[0]'" in report


@pytest.mark.parametrize("body, named", [
    ("grid: {task.forse_N: [40]}\n", "sweep spec grid key 'task.forse_N' = 40: "),
    ("grid: {task.force_N: [40, fast]}\n", "sweep spec grid key 'task.force_N' = fast: "),
    ("points: [['task.force_N=40'], ['gains.K_Pr=-1']]\n",
     "sweep spec point-001 (gains.K_Pr=-1): scenario field 'gains.K_Pr'"),
    ("grid: {task.force_N: [40]}\ncontroller: pid\n", "sweep spec field 'controller'"),
    ("grid: {task.force_N: [40]}\nset: [gains.KPr=5]\n",
     "sweep spec scenario (scenario, scenario_name, set): "),
])
def test_a_typo_in_the_spec_is_exit_2_before_anything_runs(tmp_path, capsys, body, named):
    """A misspelled grid key used to be a row ("refused at load") and exit 0, counted among
    the physics refusals."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + body)
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"grinding-sweep: error: {named}"), err
    assert not out.exists()  # nothing run or written


def test_an_unreachable_scheduler_is_reported_before_anything_is_written(tmp_path, capsys):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "grid: {task.force_N: [60]}\n")
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        "grinding-sweep: error: --scheduler tcp://127.0.0.1:9: cannot connect"), err
    assert not out.exists()


def test_a_refusal_says_whether_its_scenario_loads_and_the_report_counts_each_kind(tmp_path):
    from grinding.evaluation.studies import ReportMarkdown, RunPoint, SweepPoint

    typo = RunPoint(SweepPoint("point-000", ["task.forse_N=40"]), str(tmp_path), "Short", None,
                    ["camera.enabled=false"], False, False)
    reach = RunPoint(SweepPoint("point-001", ["wall.distance_m=1.6"]), str(tmp_path), "Short",
                     None, ["camera.enabled=false"], False, False)
    assert typo["exit_code"] == 2 and typo["refusal"] == "scenario"
    assert reach["exit_code"] == 2 and reach["refusal"] == "path"
    spec = SweepSpec(scenario_name="Short", points=[["task.forse_N=40"], ["wall.distance_m=1.6"]])
    text = ReportMarkdown(spec, [{**typo, "set": "task.forse_N=40"},
                                 {**reach, "set": "wall.distance_m=1.6"}], "x")
    assert ("2 points: 0 meet every bound, 1 refused at load by the path's checks (reach, joint "
            "limits, torque, the wrist on a soft wall), 1 refused as invalid scenarios (a field "
            "or value), 0 miss a bound or failed.") in text
    assert "| invalid scenario: grinding-sim: error: " in text


def test_spec_points_are_the_grids_product():
    spec = SweepSpec(scenario_name="Short", grid={"a.b": [1, 2], "c": [[0, 1], "x"]})
    points = SpecPoints(spec)
    assert [p.sets for p in points] == [["a.b=1", "c=[0, 1]"], ["a.b=1", "c=x"],
                                        ["a.b=2", "c=[0, 1]"], ["a.b=2", "c=x"]]
    assert points[1].values == {"a.b": 1, "c": "x"}


@pytest.mark.parametrize("text, field", [
    ("scenario_name: Short\ngrid: {a: [1]}\npoints: [['a=1']]\n", "exactly one"),
    ("scenario_name: Short\n", "exactly one"),
    ("scenario_name: Short\ngridd: {a: [1]}\n", "gridd"),
    ("scenario_name: Short\ngrid: {a: []}\n", "grid"),
    ("scenario_name: Short\npoints: [a=1]\n", "points"),
    ("[1, 2]\n", "mapping"),
    ("scenario_name: Short\npoints: [['a=1']]\ncauses: {'a=2': 'x'}\n", "causes"),
    ("scenario_name: Short\ngrid: {a: [1]}\ncauses: {'a=1': 'x'}\n", "causes"),
])
def test_bad_specs_are_refused_naming_the_field(tmp_path, text, field):
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=field):
        LoadSweepSpec(path)


def test_bad_input_exits_2(tmp_path, capsys):
    assert main([str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o")]) == 2
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "grid: {task.force_N: [60]}\n")
    assert main([str(spec), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert all(line.startswith("grinding-sweep: error:") for line in err)


def test_the_report_lists_each_points_verdict_against_the_bounds():
    from grinding.evaluation.studies import ReportMarkdown, Violations

    spec = SweepSpec(scenario_name="Short", grid={"task.force_N": [60, 80, 200]}, bounds={
        "force_error_max_N": {"max": 5.0}, "completed": {"equals": True}}, title="T")
    rows = [
        {"point": "point-000", "task.force_N": 60, "exit_code": 0, "force_error_max_N": 1.2,
         "completed": True},
        {"point": "point-001", "task.force_N": 80, "exit_code": 1, "force_error_max_N": 7.5,
         "completed": False},
        {"point": "point-002", "task.force_N": 200, "exit_code": 2,
         "error": "grinding-sim: error: scenario field 'task.force_N': too much"},
    ]
    assert Violations(rows[0], spec.bounds) == []
    # A value that rounds to its bound is shown with the digits that tell them apart.
    assert Violations({"force_error_max_N": 5.004, "completed": True}, spec.bounds) == [
        "force_error_max_N = 5.004 > 5"]
    assert Violations(rows[1], spec.bounds) == ["force_error_max_N = 7.5 > 5",
                                                "completed = False (needs True)"]
    text = ReportMarkdown(spec, rows, "grinding-sweep spec.yaml")
    assert "3 points: 1 meet every bound, 1 refused at load" in text
    lines = [line for line in text.splitlines() if line.startswith("| point-")]
    assert lines[0].endswith("| meets the bounds |")
    assert "misses: force_error_max_N = 7.5 > 5" in lines[1]
    assert "refused at load" in lines[2] and "task.force_N" in lines[2]


def test_a_python_that_dies_on_start_is_a_failure_not_an_incomplete_run(tmp_path, monkeypatch):
    # Exit 1 without a metrics.json (an import error, a venv replaced under the
    # study) must not pass for "ran and did not complete".
    from grinding.evaluation import studies as sweep

    dies = ("import sys; sys.stderr.write('Traceback ...\\nImportError: no grinding\\n'); "
            "sys.exit(1)")
    monkeypatch.setattr(sweep, "GRINDING_SIM", (sys.executable, "-c", dies))
    point = sweep.SweepPoint(name="point-000", sets=[], values={})
    row = sweep.RunPoint(point, str(tmp_path), "Short", None, [], False, False)
    assert row["exit_code"] == 1 and row["error"] == "ImportError: no grinding"
    assert "ImportError" in (tmp_path / "point-000" / "stderr.txt").read_text()
    assert sweep._Line(row, 1, 1, {}).endswith("failed: ImportError: no grinding")
    # grinding-sweep's count of points that failed to run (its exit code) agrees.
    assert sweep.FailedToRun(row)
    assert not sweep.FailedToRun({"exit_code": 2, "error": "scenario field 'task.force_N': ..."})
    assert not sweep.FailedToRun({"exit_code": 1, "error": None})


def test_a_results_csv_reads_back_typed_and_reports_the_same(tmp_path):
    from grinding.evaluation.studies import ReadResultsCsv, ReportMarkdown, WriteResultsCsv

    rows = [{"point": "point-000", "task.force_N": 60, "exit_code": 0, "completed": True,
             "force_error_max_N": 1.25, "removal_uniformity": 0.2, "error": None},
            {"point": "point-001", "task.force_N": 80, "exit_code": 1, "completed": False,
             "force_error_max_N": 7.5, "removal_uniformity": 0.6, "error": None}]
    WriteResultsCsv(tmp_path / "results.csv", rows)
    again = ReadResultsCsv(tmp_path / "results.csv")
    assert again == rows
    spec = SweepSpec(grid={"task.force_N": [60, 80]}, bounds={"completed": {"equals": True}},
                     columns=["removal_uniformity"])
    text = ReportMarkdown(spec, again, "grinding-sweep spec.yaml", spec.columns)
    assert "| point | task.force_N | completed | removal_uniformity | verdict |" in text
    assert ReportMarkdown(spec, again, "x", spec.columns) == ReportMarkdown(
        spec, rows, "x", spec.columns)
    # A point list's empty set (the scenario as it is) reads back as an empty cell.
    listed = SweepSpec(points=[[], ["task.force_N=60"]], bounds={"completed": {"equals": True}})
    empty = [{"point": "point-000", "set": "", "exit_code": 0, "completed": True, "error": None}]
    WriteResultsCsv(tmp_path / "listed.csv", empty)
    text = ReportMarkdown(listed, ReadResultsCsv(tmp_path / "listed.csv"), "x")
    assert "| point-000 |  | True | meets the bounds |" in text


def test_a_resumed_study_keeps_only_the_rows_of_its_points_that_ran(tmp_path):
    """ReusableRows, the check grinding-sweep --resume and the impact study share."""
    from grinding.evaluation.studies import (
        ReadResultsCsv,
        ReusableRows,
        SweepPoint,
        WriteResultsCsv,
    )

    points = [SweepPoint("point-000", ["task.force_N=60"]), SweepPoint("point-001", []),
              SweepPoint("point-002", ["task.force_N=80"]),
              SweepPoint("point-003", ["task.force_N=90"])]
    rows = [{"point": "point-000", "settings": "task.force_N=60", "exit_code": 1, "error": None},
            # The scenario as it is: its empty settings read back as an empty cell.
            {"point": "point-001", "settings": "", "exit_code": 2, "error": "reach"},
            # Another study's run of that name: other settings, run again.
            {"point": "point-002", "settings": "task.force_N=60", "exit_code": 0, "error": None},
            # Its worker lost: run again.
            {"point": "point-003", "settings": "task.force_N=90", "exit_code": -1,
             "error": "its worker was lost"},
            # Not a point of this study.
            {"point": "point-004", "settings": "", "exit_code": 0, "error": None}]
    WriteResultsCsv(tmp_path / "results.csv", rows)
    kept = ReusableRows(ReadResultsCsv(tmp_path / "results.csv"), points)
    assert set(kept) == {"point-000", "point-001"}
    assert kept["point-000"]["exit_code"] == 1
    # The point's settings decide, not its name: the same row under changed overrides is refused.
    changed = [SweepPoint("point-000", ["task.force_N=61"])]
    assert ReusableRows(rows, changed) == {}


def test_a_spec_with_bad_columns_is_refused(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "grid: {task.force_N: [60]}\ncolumns: removal_uniformity\n")
    with pytest.raises(ScenarioError, match="'columns'"):
        LoadSweepSpec(spec)


def test_report_only_writes_the_report_again_from_the_csv(tmp_path):
    from grinding.evaluation.studies import WriteResultsCsv

    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "description: the first words\ngrid:\n  task.force_N: [60, 80]\n"
                    "bounds: {force_error_max_N: {max: 5.0}}\n")
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out), "--report-only"]) == 2  # nothing to report
    out.mkdir()
    WriteResultsCsv(out / "results.csv", [
        {"point": "point-000", "task.force_N": 60, "exit_code": 0, "error": None,
         "force_error_max_N": 1.0},
        {"point": "point-001", "task.force_N": 80, "exit_code": 1, "error": None,
         "force_error_max_N": 7.5}])
    spec.write_text(spec.read_text().replace("the first words", "the second words"))
    assert main([str(spec), "--out", str(out), "--report-only"]) == 0
    text = (out / "results.md").read_text()
    assert "the second words" in text and "--report-only" not in text
    assert "misses: force_error_max_N = 7.5 > 5" in text
    assert not (out / "point-000").exists()  # nothing ran


def test_a_miss_carries_its_stated_cause_and_the_report_counts_those_without():
    from grinding.evaluation.studies import ReportMarkdown

    spec = SweepSpec(scenario_name="Short", points=[["a=1"], ["a=2"], ["a=3", "b=1"], ["a=4"]],
                     bounds={"force_error_max_N": {"max": 5.0}},
                     causes={"a=2": "the noise; a longer filter fixes it",
                             "a=3; b=1": "none any more", "a=4": "never shown"})
    rows = [{"point": f"point-00{i}", "set": "; ".join(p), "exit_code": 0,
             "force_error_max_N": e} for i, (p, e) in enumerate(zip(
                 spec.points, (7.0, 9.0, 1.0, 8.0), strict=True))]
    rows[3].update(exit_code=2, error="refused")
    text = ReportMarkdown(spec, rows, "x")
    lines = [line for line in text.splitlines() if line.startswith("| point-")]
    assert "Cause:" not in lines[0]  # a miss without a stated cause
    assert lines[1].endswith("force_error_max_N = 9 > 5. Cause: the noise; a longer filter "
                             "fixes it |")
    assert "meets the bounds (its stated cause is stale)" in lines[2]
    assert "Cause:" not in lines[3]  # refused at load: the refusal is the reason
    assert ("Of the 2 that miss, 1 have their cause (and the fix, where one was found) in the "
            "verdict, 1 not; 1 with a stated cause meet the bounds (the cause is stale).") in text


# ---------------------------------------------------------------------------
# A study that survives its engine: lost workers, interrupts, resuming.

SWEEP = [sys.executable, "-m", "grinding.apps.sweep"]


def _RunningPoint(out, points, process) -> tuple[str, int]:
    """(point, pid of its grinding-sim) once a point's run holds its folder."""
    def held():
        if process.poll() is not None:
            pytest.fail(f"the sweep ended first: {process.communicate()}")
        for name in points:
            pid = HolderPid(out / name)
            if pid is not None and pid != process.pid:
                return name, pid
        return None
    return WaitFor(held, "a point's run to hold its folder")


def test_the_local_cluster_keeps_off_port_8787_and_its_warnings_out(capsys):
    """Dask's dashboard on its fixed port warned 'Port 8787 is already in use' into the output
    and the tests' warnings."""
    taken = socket.socket()
    try:
        taken.bind(("0.0.0.0", 8787))
        taken.listen()
    except OSError:
        pass  # taken already: the premise holds either way
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            client = MakeClient(None, 1)
            CloseClient(client)
    finally:
        taken.close()
    assert [str(w.message) for w in caught] == []
    captured = capsys.readouterr()
    assert "8787" not in captured.err + captured.out


def test_a_killed_sweep_ends_its_running_points(tmp_path):
    """SIGTERM to grinding-sweep used to orphan the running grinding-sim, which went on."""
    spec = tmp_path / "spec.yaml"
    spec.write_text("scenario_name: Short\nduration_s: 100\npoints: [['task.force_N=60']]\n")
    out = tmp_path / "out"
    sweep = subprocess.Popen([*SWEEP, str(spec), "--out", str(out), "--workers", "1"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _, run = _RunningPoint(out, ["point-000"], sweep)
    finally:
        sweep.send_signal(signal.SIGTERM)
        _, err = sweep.communicate(timeout=600)
    assert sweep.returncode == 143, err
    assert not Alive(run)  # ended with the sweep, not after it
    metrics = json.loads((out / "point-000" / "metrics.json").read_text())
    assert metrics["ended"] == "SIGTERM"  # it wrote what it logged
    assert not (out / "results.csv").exists()  # no row: --resume runs it again
    assert "--resume finishes the study" in err


@pytest.mark.slow
def test_resume_after_ctrl_c_runs_only_the_points_without_rows(tmp_path, capsys):
    """Running the spec again used to run every point again."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "grid: {task.force_N: [60, 70, 80]}\n")
    out = tmp_path / "out"
    sweep = subprocess.Popen([*SWEEP, str(spec), "--out", str(out), "--workers", "1"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        WaitFor(lambda: (out / "results.csv").is_file() or sweep.poll() is not None,
                "the first row")
    finally:
        sweep.send_signal(signal.SIGINT)
        _, err = sweep.communicate(timeout=600)
    assert sweep.returncode == 130, err
    first = _Rows(out / "results.csv")
    assert len(first) in (1, 2)  # the point running at the Ctrl-C has no row
    done = {r["point"]: (out / r["point"] / "metrics.json").stat() for r in first}
    # Another spec is not resumed into this folder; the folder is not run over either.
    other = tmp_path / "other.yaml"
    other.write_text(SHORT + "grid: {task.force_N: [60, 70, 90]}\n")
    assert main([str(other), "--out", str(out), "--resume"]) == 2
    assert "holds another spec's study" in capsys.readouterr().err
    assert main([str(spec), "--out", str(out)]) == 2
    assert "pass --overwrite" in capsys.readouterr().err
    assert main([str(spec), "--out", str(out), "--resume", "--workers", "1"]) == 0
    err = capsys.readouterr().err
    assert f"resuming: {len(first)} of 3 points have their rows; running {3 - len(first)}" in err
    rows = _Rows(out / "results.csv")
    assert [r["point"] for r in rows] == ["point-000", "point-001", "point-002"]
    assert {r["spec_hash"] for r in rows} == {SpecHash(LoadSweepSpec(spec))}
    assert all(r["exit_code"] == "1" and not r["error"] for r in rows)
    for name, stat in done.items():  # a finished point's folder is not touched
        again = (out / name / "metrics.json").stat()
        assert (again.st_ino, again.st_mtime_ns) == (stat.st_ino, stat.st_mtime_ns)
    assert f"[{len(first) + 1}/3]" in err  # numbered after the finished rows


def _LocalCluster(workers: int):
    """A Dask cluster of ``workers`` worker processes on this machine (a user's --scheduler)."""
    from dask.distributed import LocalCluster

    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                        dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_is_run_again_and_the_sweep_ends(tmp_path):
    """kill -9 on a worker used to hang the client, orphan its run and run points twice."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "grid: {task.force_N: [60, 70, 80]}\n")
    out = tmp_path / "out"
    points = ["point-000", "point-001", "point-002"]
    with _LocalCluster(2) as cluster:
        # The sweep's own bound: a point silent for 30 s counts as lost, whatever the
        # scheduler notices (the old client waited on the scheduler alone and hung).
        sweep = subprocess.Popen([*SWEEP, str(spec), "--out", str(out), "--scheduler",
                                  cluster.scheduler_address, "--heartbeat-timeout", "30"],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            name, run = _RunningPoint(out, points, sweep)
            os.kill(ParentPid(run), signal.SIGKILL)  # its worker
            stdout, err = sweep.communicate(timeout=900)
        finally:
            if sweep.poll() is None:
                sweep.kill()
    assert sweep.returncode == 0, err
    assert f"{name}: its worker " in err and "was lost" in err
    rows = _Rows(out / "results.csv")
    assert [r["point"] for r in rows] == points
    assert all(r["exit_code"] == "1" and not r["error"] for r in rows), rows
    WaitFor(lambda: not Alive(run), "the lost worker's run to end")
    metrics = json.loads((out / name / "metrics.json").read_text())
    assert metrics["ended"] == "end"  # the run again, not the lost one's remains


@pytest.mark.slow
def test_a_silent_worker_does_not_hang_the_sweep(tmp_path):
    """A worker that stops answering (SIGSTOP) while it runs a point: after the heartbeat's
    bound the point runs on another worker."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "grid: {task.force_N: [60, 70, 80]}\n")
    out = tmp_path / "out"
    points = ["point-000", "point-001", "point-002"]
    stopped = None
    with _LocalCluster(2) as cluster:
        sweep = subprocess.Popen([*SWEEP, str(spec), "--out", str(out), "--scheduler",
                                  cluster.scheduler_address, "--heartbeat-timeout", "5"],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            name, run = _RunningPoint(out, points, sweep)
            stopped = ParentPid(run)
            os.kill(stopped, signal.SIGSTOP)
            _, err = sweep.communicate(timeout=900)
        finally:
            if stopped is not None:
                os.kill(stopped, signal.SIGCONT)
            if sweep.poll() is None:
                sweep.kill()
    assert sweep.returncode == 0, err
    assert f"{name}: no report of it from its worker " in err
    rows = _Rows(out / "results.csv")
    assert [r["point"] for r in rows] == points
    assert all(r["exit_code"] == "1" and not r["error"] for r in rows), rows


@pytest.mark.slow
def test_a_point_whose_worker_is_lost_twice_is_a_row_with_its_error(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "grid: {task.force_N: [60, 70]}\n")
    out = tmp_path / "out"
    with _LocalCluster(2) as cluster:
        sweep = subprocess.Popen([*SWEEP, str(spec), "--out", str(out), "--scheduler",
                                  cluster.scheduler_address], stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
        try:
            name, first = _RunningPoint(out, ["point-000", "point-001"], sweep)
            os.kill(ParentPid(first), signal.SIGKILL)
            again = WaitFor(lambda: (HolderPid(out / name) not in (None, first)
                                     and HolderPid(out / name)) or sweep.poll() is not None,
                            "the point's second run")
            assert sweep.poll() is None
            os.kill(ParentPid(again), signal.SIGKILL)
            _, err = sweep.communicate(timeout=900)
        finally:
            if sweep.poll() is None:
                sweep.kill()
    assert sweep.returncode == 1, err  # a point failed to run
    rows = {r["point"]: r for r in _Rows(out / "results.csv")}
    assert rows[name]["exit_code"] == "-1"
    # Lost twice, it is given up: after its two runs, or after a third that Dask's scheduler
    # began on its own before the study saw the second loss (the study stops that one).
    assert re.search(r"(was|were) lost, after [23] runs \(on tcp://", rows[name]["error"]), \
        rows[name]["error"]
    other = next(r for n, r in rows.items() if n != name)
    assert other["exit_code"] == "1" and not other["error"]
