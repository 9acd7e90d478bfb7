"""Runs that explain themselves: what a run's folder holds and what the console says.

Every run (direct, LCM; the loopback in test_hardware_loopback.py) writes
``scenario.yaml``, the effective scenario, which ``--scenario`` loads back to
the same run; a run that does not complete says why (``failure`` or
``safety_stop``), in metrics.json and on the console; the ``wrote`` line
lists the files actually written; ``grinding-bench`` and ``grinding-faults``
write into a new folder under runs/ unless told otherwise; every ``--help``
is plain text with its exit codes. The runs are tiny (``--duration``, a start
near the wall) and the figures, tested in test_figures.py, are skipped
(``MakeFigures`` replaced) where they are not the point.
"""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

import grinding.evaluation.figures as figures
from grinding.apps import bench as bench_app
from grinding.apps import camera_calibration as calibration_app
from grinding.apps import faults as faults_app
from grinding.apps import fri_bridge as bridge_app
from grinding.apps import replay as replay_app
from grinding.apps import sim as sim_app
from grinding.apps.common import DescribeFiles
from grinding.config import LoadScenario, ScenarioError, ScenarioNames
from grinding.evaluation.hardware_runs import RunOnLcm
from grinding.evaluation.run import IncompleteReason

TINY = ["--scenario-name", "Short", "--quiet", "--no-replay", "--duration", "0.3"]


@pytest.fixture
def no_figures(monkeypatch):
    monkeypatch.setattr(figures, "MakeFigures", lambda log, metrics, out_dir: None)


def _Metrics(folder: Path) -> dict:
    return json.loads((folder / "metrics.json").read_text())


def test_a_run_reloaded_from_its_scenario_yaml_is_the_same_run(tmp_path, no_figures):
    first, again = tmp_path / "first", tmp_path / "again"
    overrides = ["--set", "seed=3", "--set", "task.force_N=60",
                 "--set", "robot.initial_q_deg=[6.0, -24.0, 0.0, 85.0, 19.0, 20.0, -108.0]"]
    assert sim_app.main(TINY + overrides + ["--out", str(first)]) == 1
    saved = LoadScenario(first / "scenario.yaml")  # its only scenario: no name needed
    assert saved.seed == 3 and saved.task.force_N == 60.0
    assert saved.robot.initial_q_deg == [6.0, -24.0, 0.0, 85.0, 19.0, 20.0, -108.0]
    assert saved.camera.enabled is False  # the geometric distance's, as run
    assert (first / "scenario.yaml").read_text().splitlines()[2] == "Short:"
    code = sim_app.main(["--scenario", str(first / "scenario.yaml"), "--quiet", "--no-replay",
                         "--duration", "0.3", "--out", str(again)])
    assert code == 1
    a, b = _Metrics(first), _Metrics(again)
    timing = {"wall_time_s", "realtime_factor"}
    assert {k: v for k, v in a.items() if k not in timing} == \
        {k: v for k, v in b.items() if k not in timing}
    assert math.isfinite(a["free_space_error_max_mm"])  # something to compare
    assert b["scenario_name"] == "Short" and b["controller"] == "smooth"
    log_a, log_b = np.load(first / "log.npz"), np.load(again / "log.npz")
    assert set(log_a.files) == set(log_b.files)
    for key in log_a.files:
        np.testing.assert_array_equal(log_a[key], log_b[key], err_msg=key)


def test_a_short_run_says_it_ended_before_the_path(tmp_path, capsys, no_figures):
    assert sim_app.main(TINY + ["--out", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    failure = _Metrics(tmp_path)["failure"]
    assert failure.startswith("the run ended at 0.300 s, before the path's end at ")
    assert f"  failure: {failure}" in out.splitlines()


def test_a_single_waypoint_says_there_is_no_stroke(tmp_path, capsys, no_figures):
    """A single waypoint and a dwell shorter than the force ramp: nothing to measure."""
    start = "task.start_distance_m=0.01"  # 1 cm in front of the waypoint: a short run
    code = sim_app.main(["--scenario-name", "Short", "--quiet", "--no-replay", "--out",
                         str(tmp_path), "--set", start, "--set", "task.waypoints_m=[[-0.06, 0.0]]",
                         "--set", "task.dwell_s=0.3"])
    assert code == 1
    metrics = _Metrics(tmp_path)
    assert metrics["safety_stop"] is None and metrics["completed"] is False
    assert metrics["failure"].startswith("no grinding to measure: the path ends at ")
    assert "single waypoint" in metrics["failure"]
    assert f"  failure: {metrics['failure']}" in capsys.readouterr().out.splitlines()


def _Complete(**changes) -> dict:
    metrics = {"grinding_samples": 100, "impact_time_s": 7.5, "grinding_end_s": 20.0,
               "contact_lost_in_grinding": False, "contact_force_min_grinding_N": 70.0}
    metrics.update(changes)
    return metrics


class _Path:
    duration = 20.0


@pytest.mark.parametrize("changes, finite, sim_time, reason", [
    ({}, True, 20.5, None),
    ({}, False, 20.5, "non-finite"),
    ({}, True, 10.0, "the run ended at 10.000 s, before the path's end at 20.000 s"),
    ({"grinding_samples": 0, "impact_time_s": math.nan}, True, 20.5, "no contact"),
    ({"grinding_samples": 0, "impact_time_s": 19.5}, True, 20.5, "before the force ramp has ended"),
    ({"contact_lost_in_grinding": True, "contact_force_min_grinding_N": 0.1}, True, 20.5,
     "contact lost while grinding: the contact force fell to 0.10 N"),
])
def test_every_way_not_to_complete_has_a_reason(changes, finite, sim_time, reason):
    s = LoadScenario(name="Short")
    got = IncompleteReason(_Complete(**changes), s, _Path, sim_time, finite)
    if reason is None:
        assert got is None
    else:
        assert reason in got


def test_the_wrote_line_lists_what_was_written(tmp_path, capsys, monkeypatch):
    # A folder with an earlier run's replay and figure in it.
    (tmp_path / "replay.html").write_text("an earlier run's")
    (tmp_path / "fig03_position.png").write_bytes(b"an earlier run's")

    def failing(log, metrics, out_dir):
        raise RuntimeError("no display")

    monkeypatch.setattr(figures, "MakeFigures", failing)
    assert sim_app.main(TINY + ["--out", str(tmp_path)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1] == f"wrote {tmp_path}/: scenario.yaml, metrics.json, log.npz"
    assert "  figures not written: RuntimeError: no display" in lines
    assert _Metrics(tmp_path)["figures_failure"] == "RuntimeError: no display"


def test_describe_files_orders_a_run_and_groups_the_figures():
    names = ["replay.html", "log.npz", "fig04_velocity.png", "metrics.json",
             "fig03_position.png", "lcm.log", "scenario.yaml", "stderr.txt"]
    assert DescribeFiles(names) == ("scenario.yaml, metrics.json, log.npz, fig03_position.png"
                                    " .. fig04_velocity.png (2 figures), replay.html, lcm.log,"
                                    " stderr.txt")
    assert DescribeFiles([]) == "nothing"


def test_an_lcm_run_writes_its_scenario_and_controller(tmp_path):
    """With no bridge answering, the run stops, saying so, and leaves its record."""
    s = LoadScenario(name="Short", overrides=["camera.enabled=false", "hardware.interface=lcm"])
    m, log = RunOnLcm(s, tmp_path, lcm=DrakeLcm("memq://"), status_timeout_s=0.05,
                      progress=False, controller="impedance", scenario_name="Arm")
    assert log == {} and m["failure"].startswith("no status message on ")
    saved = _Metrics(tmp_path)
    assert saved["controller"] == "impedance" and saved["failure"] == m["failure"]
    assert LoadScenario(tmp_path / "scenario.yaml").hardware.interface == "lcm"
    assert LoadScenario(tmp_path / "scenario.yaml", name="Arm").task == s.task
    assert (tmp_path / "lcm.log").is_file()


def test_replay_takes_the_runs_controller_or_says_to_name_it(tmp_path, capsys):
    log = tmp_path / "lcm.log"
    log.write_bytes(b"")
    (tmp_path / "metrics.json").write_text(json.dumps({"controller": "admittance"}))
    assert replay_app.RunController(log) == "admittance"
    (tmp_path / "metrics.json").write_text(json.dumps({"completed": False}))
    with pytest.raises(ScenarioError, match="pass --controller"):
        replay_app.RunController(log)
    s = LoadScenario(name="Short")
    from grinding.config import WriteScenario

    WriteScenario(tmp_path / "scenario.yaml", s, "Short")
    assert replay_app.main([str(log)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pass --controller" in err[0]


def test_bench_writes_into_a_new_run_folder_by_default(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    written = []
    monkeypatch.setattr(bench_app, "RunBench", lambda *args, **kwargs: {"targets": []})

    def write(results, out):
        out.mkdir(parents=True)
        (out / "results.md").write_text("")
        written.append(out)

    monkeypatch.setattr(bench_app, "WriteResults", write)
    assert bench_app.main([]) == 0
    (out,) = written
    assert out.parent == Path("runs") and re.fullmatch(r"bench-\d{8}-\d{6}", out.name)
    assert capsys.readouterr().out.splitlines()[-1] == f"wrote {out}/: results.md"


def test_faults_writes_into_a_new_run_folder_by_default(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    folders = []

    def run_matrix(rows, name, overrides, runs, jobs, echo):
        folders.append(runs)
        return []

    monkeypatch.setattr(faults_app, "RunMatrix", run_matrix)
    assert faults_app.main(["--only", "none"]) == 0
    (runs,) = folders
    assert runs.parent == Path("runs") and re.fullmatch(r"faults-\d{8}-\d{6}", runs.name)
    assert (runs / "faults.md").is_file() and (runs / "faults.json").is_file()
    assert "Regenerate with `grinding-faults --only none`" in (runs / "faults.md").read_text()
    # The committed table: --out names the report's folder; the runs stay under runs/.
    assert faults_app.main(["--only", "none", "--out", "report"]) == 0
    assert (tmp_path / "report" / "faults.md").is_file()
    assert folders[1].parent == Path("runs")
    assert "`grinding-faults --only none --out report`" in (
        tmp_path / "report" / "faults.md").read_text()


@pytest.mark.parametrize("main", [sim_app.main, replay_app.main, bench_app.main,
                                  faults_app.main, bridge_app.main, calibration_app.main],
                         ids=["sim", "replay", "bench", "faults", "fri-bridge", "calibration"])
def test_help_is_plain_text_with_exit_codes(main, capsys):
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    text = capsys.readouterr().out
    assert "``" not in text and ":func:" not in text
    assert "exit codes:" in text and re.search(r"^  2 +bad input", text, re.M)


def test_sim_help_names_the_scenarios_and_shows_set(capsys):
    with pytest.raises(SystemExit):
        sim_app.main(["--help"])
    text = capsys.readouterr().out
    names = ScenarioNames()
    assert names == ["Paper", "TiltedWall", "NearWall", "Short", "PaperAsPrinted", "UnknownTilt"]
    assert f"scenarios in grinding.scenarios.yaml: {', '.join(names)}" in text
    assert re.search(r"^  grinding-sim .*--set task\.force_N=60", text, re.M)
    for code in ("0", "1", "2", "130"):
        assert re.search(rf"^  {code} ", text, re.M), code
