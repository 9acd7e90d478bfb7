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
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

import grinding.evaluation.figures as figures
from conftest import WaitFor
from grinding.apps import bench as bench_app
from grinding.apps import camera_calibration as calibration_app
from grinding.apps import faults as faults_app
from grinding.apps import fri_bridge as bridge_app
from grinding.apps import replay as replay_app
from grinding.apps import sim as sim_app
from grinding.apps.common import DescribeFiles
from grinding.config import LoadScenario, ScenarioNames
from grinding.config.outputs import Holder, HolderPid
from grinding.evaluation.hardware_runs import RunOnLcm
from grinding.evaluation.run import IncompleteReason

TINY = ["--scenario-name", "Short", "--quiet", "--no-replay", "--duration", "0.3"]
# grinding-sim in its own process; a run long enough to be stopped while it runs.
SIM = [sys.executable, "-m", "grinding"]
LONG = ["--scenario-name", "Short", "--quiet", "--no-replay", "--no-figures", "--duration", "100"]


@pytest.fixture
def no_figures(monkeypatch):
    monkeypatch.setattr(figures, "MakeFigures", lambda log, metrics, out_dir: None)


def _Metrics(folder: Path) -> dict:
    return json.loads((folder / "metrics.json").read_text())


@pytest.mark.slow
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
    assert _Metrics(tmp_path)["ended"] == "end"  # --duration's end: not an interrupt
    assert f"  failure: {failure}" in out.splitlines()


@pytest.mark.slow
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
    # A folder with an earlier run's replay and figure in it, replaced.
    (tmp_path / "replay.html").write_text("an earlier run's")
    (tmp_path / "fig03_position.png").write_bytes(b"an earlier run's")

    def failing(log, metrics, out_dir):
        raise RuntimeError("no display")

    monkeypatch.setattr(figures, "MakeFigures", failing)
    assert sim_app.main(TINY + ["--out", str(tmp_path), "--overwrite"]) == 1
    assert not (tmp_path / "replay.html").exists()
    assert not (tmp_path / "fig03_position.png").exists()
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




@pytest.mark.slow
def test_bench_writes_into_a_new_run_folder_by_default(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    written = []
    monkeypatch.setattr(bench_app, "RunBench", lambda *args, **kwargs: {"targets": []})

    def write(results, out):
        assert out.is_dir()  # made and held before anything ran
        (out / "results.md").write_text("")
        written.append(out)

    monkeypatch.setattr(bench_app, "WriteResults", write)
    assert bench_app.main([]) == 0
    (out,) = written
    assert out.parent == Path("runs") and re.fullmatch(r"bench-\d{8}-\d{6}", out.name)
    assert capsys.readouterr().out.splitlines()[-1] == f"wrote {out}/: results.md"


@pytest.mark.slow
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


# ---------------------------------------------------------------------------
# One run per folder, and every file whole or absent, however the run ends.


def _WholeOrAbsent(folder: Path) -> list[str]:
    """The folder's files under their own names, each checked readable in full; hidden
    temporaries of a killed writer may remain beside them."""
    names = sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))
    for name in names:
        path = folder / name
        if name == "scenario.yaml":
            LoadScenario(path)
        elif name == "metrics.json":
            json.loads(path.read_text())
        elif name == "log.npz":
            with np.load(path) as log:
                for key in log.files:
                    log[key]  # every member decompresses
    return names


def _Interrupted(process: subprocess.Popen, sig: int) -> tuple[int, str]:
    process.send_signal(sig)
    _, err = process.communicate(timeout=600)
    return process.returncode, err


@pytest.mark.slow
def test_a_second_run_into_a_held_folder_is_refused_at_once(tmp_path, capsys):
    """Two runs into one --out used to mix their files, each exiting 0."""
    out = tmp_path / "run"
    first = subprocess.Popen([*SIM, *LONG, "--set", "task.force_N=60", "--out", str(out)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        WaitFor(lambda: HolderPid(out) == first.pid or first.poll() is not None,
                "the first run to hold its folder")
        assert first.poll() is None  # the premise: it is running
        code = sim_app.main(["--scenario-name", "Short", "--quiet", "--no-replay", "--duration",
                             "0.3", "--set", "task.force_N=100", "--out", str(out)])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1, err
        assert err[0].startswith(f"grinding-sim: error: --out {out}: another run is writing "
                                 f"into it (pid {first.pid}: ")
    finally:
        code, _ = _Interrupted(first, signal.SIGINT)
    assert code == 130
    # The folder is the first run's alone.
    assert LoadScenario(out / "scenario.yaml").task.force_N == 60.0
    metrics = _Metrics(out)
    assert metrics["ended"] == "SIGINT" and metrics["failure"] == "interrupted (SIGINT)"
    with np.load(out / "log.npz") as log:
        assert np.all(log["F_d"] <= 60.0)
    assert Holder(out) is None


def test_a_rerun_into_an_old_folder_is_refused_and_overwrite_replaces_only_its_files(
        tmp_path, capsys, no_figures):
    out = tmp_path / "run"
    assert sim_app.main(TINY + ["--set", "task.force_N=80", "--out", str(out)]) == 1
    for name in ("fig03_position.png", "replay.html"):  # the old run's figures and replay
        (out / name).write_bytes(b"an earlier run's")
    (out / "notes.txt").write_text("the user's own")
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    capsys.readouterr()
    assert sim_app.main(TINY + ["--set", "task.force_N=60", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds an earlier run's files" in err[0]
    assert "--overwrite" in err[0] and "fig03_position.png" in err[0]
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    assert sim_app.main(TINY + ["--set", "task.force_N=60", "--out", str(out),
                                "--overwrite"]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1] == f"wrote {out}/: scenario.yaml, metrics.json, log.npz"
    assert _WholeOrAbsent(out) == ["log.npz", "metrics.json", "notes.txt", "scenario.yaml"]
    assert (out / "notes.txt").read_text() == "the user's own"
    assert LoadScenario(out / "scenario.yaml").task.force_N == 60.0


@pytest.mark.slow
def test_a_second_ctrl_c_while_the_outputs_are_written_leaves_whole_files_or_none(
        tmp_path, monkeypatch):
    """The first Ctrl-C stops the run; a second one, a real SIGINT, comes while log.npz is
    being written (half of it on disk): it used to leave log.npz unreadable."""
    import grinding.evaluation.run as run

    class InterruptedSimulator(run.Simulator):
        """The first Ctrl-C, inside the run's one AdvanceTo, once past 0.25 s."""

        def set_monitor(self, monitor):
            def interrupted(context):
                if context.get_time() > 0.25:
                    raise KeyboardInterrupt
                return monitor(context)
            super().set_monitor(interrupted)

    savez = np.savez_compressed

    def second_ctrl_c(file, **arrays):
        with open(file, "wb") as f:  # half an archive, then the signal
            f.write(b"PK\x03\x04" + bytes(4096))
            f.flush()
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(600)  # the KeyboardInterrupt ends it
        savez(file, **arrays)  # pragma: no cover

    monkeypatch.setattr(run, "Simulator", InterruptedSimulator)
    monkeypatch.setattr(np, "savez_compressed", second_ctrl_c)
    s = LoadScenario(name="Short", overrides=["camera.enabled=false"])
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        run.RunScenario(s, out_dir=out, replay=False, figures=False, progress=False,
                        duration_s=1.0)
    assert _WholeOrAbsent(out) == ["scenario.yaml"]  # log.npz (and what follows) not written
    assert [p.name for p in out.iterdir() if ".tmp-" in p.name] == []  # nor left half
    assert Holder(out) is None


# A grinding-sim whose log.npz write stops halfway, until the test kills it.
_HALF_WRITTEN = textwrap.dedent("""
    import io, os, sys, time
    import numpy as np

    savez = np.savez_compressed

    def half_written(file, **arrays):
        buffer = io.BytesIO()
        savez(buffer, **arrays)
        data = buffer.getvalue()
        with open(file, "wb") as f:
            f.write(data[: len(data) // 2])
            f.flush()
            open(os.environ["HALF_WRITTEN"], "w").write(str(file))
            time.sleep(600)

    np.savez_compressed = half_written
    from grinding.apps.sim import main
    sys.exit(main(sys.argv[1:]))
""")


@pytest.mark.slow
def test_sigkill_while_writing_leaves_no_file_half_written(tmp_path, capsys, no_figures):
    """SIGKILL halfway through log.npz used to leave a truncated log.npz under its name."""
    out, mark = tmp_path / "run", tmp_path / "half_written"
    run = subprocess.Popen([sys.executable, "-c", _HALF_WRITTEN, *TINY, "--out", str(out)],
                           env={**os.environ, "HALF_WRITTEN": str(mark)},
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        WaitFor(lambda: mark.is_file() or run.poll() is not None, "the write to begin")
    finally:
        run.kill()
        run.wait(timeout=600)
    assert run.returncode == -signal.SIGKILL
    written_to = Path(mark.read_text())
    assert written_to.parent == out and written_to.name != "log.npz"  # a temporary
    assert _WholeOrAbsent(out) == ["scenario.yaml"]
    assert Holder(out) is None  # the kernel released the folder
    # The next run replaces the killed one's files, its temporary too.
    assert sim_app.main(TINY + ["--out", str(out)]) == 2
    assert written_to.name in capsys.readouterr().err
    assert sim_app.main(TINY + ["--out", str(out), "--overwrite"]) == 1
    assert sorted(p.name for p in out.iterdir()) == [".grinding.lock", "log.npz",
                                                     "metrics.json", "scenario.yaml"]


@pytest.mark.slow
def test_sigterm_is_handled_as_ctrl_c(tmp_path):
    """SIGTERM used to kill a run with only scenario.yaml written."""
    out = tmp_path / "run"
    run = subprocess.Popen([*SIM, *LONG, "--out", str(out)], stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True)
    try:
        WaitFor(lambda: (out / "scenario.yaml").is_file() or run.poll() is not None,
                "the run to start")
    finally:
        code, err = _Interrupted(run, signal.SIGTERM)
    assert code == 143, err
    assert err.strip().splitlines()[-1] == (f"grinding-sim: interrupted (SIGTERM); wrote {out}/:"
                                            " scenario.yaml, metrics.json, log.npz")
    assert _WholeOrAbsent(out) == ["log.npz", "metrics.json", "scenario.yaml"]
    metrics = _Metrics(out)
    assert metrics["ended"] == "SIGTERM" and metrics["failure"] == "interrupted (SIGTERM)"
    assert metrics["completed"] is False


@pytest.mark.parametrize("where", ["/proc/grinding-nowhere", "/sys/kernel", "read-only"])
def test_an_unwritable_out_is_one_line_before_anything_is_simulated(tmp_path, capsys,
                                                                    monkeypatch, where):
    """A read-only folder (for root too: /sys/kernel) or /proc/foo used to give exit 1 and a
    traceback."""
    import grinding.evaluation.run as run

    if where == "read-only":
        if os.geteuid() == 0:
            pytest.skip("root writes into a read-only folder (/sys/kernel covers it)")
        out = tmp_path / "ro"
        out.mkdir()
        out.chmod(0o555)
    else:
        out = Path(where)

    def simulated(*args, **kwargs):
        raise AssertionError("simulated before --out was checked")

    monkeypatch.setattr(run, "RunScenario", simulated)
    try:
        code = sim_app.main(TINY + ["--out", str(out)])
    finally:
        if where == "read-only":
            out.chmod(0o755)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and captured.out == ""
    assert lines[0].startswith(f"grinding-sim: error: --out {out}: cannot ")


@pytest.mark.slow
def test_progress_is_a_bar_on_a_terminal_and_lines_elsewhere(tmp_path, capsys, no_figures):
    """The bar's carriage returns used to fill log files."""
    assert sim_app.main(["--scenario-name", "Short", "--no-replay", "--duration", "0.3",
                         "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "\r" not in err
    assert err.splitlines() == ["ended at 0.30/0.30 s sim in the approach (its end), "
                                + err.splitlines()[0].rsplit(", ", 1)[1]]
    # On a terminal: the bar, redrawn in place.
    from pydrake.systems.analysis import Simulator

    from grinding.diagrams.closed_loop import BuildClosedLoop, RunMonitor

    class Terminal:
        text = ""

        def isatty(self):
            return True

        def write(self, text):
            self.text += text

        def flush(self):
            pass

    s = LoadScenario(name="Short", overrides=["camera.enabled=false"])
    loop = BuildClosedLoop(s)
    simulator = Simulator(loop.diagram)
    terminal = Terminal()
    monitor = RunMonitor(loop.controller, simulator.get_mutable_context(), s, 1.0,
                         stream=terminal)
    monitor(simulator.get_context())
    monitor.Finish()
    assert terminal.text.startswith("\r[") and terminal.text.endswith("\n")
