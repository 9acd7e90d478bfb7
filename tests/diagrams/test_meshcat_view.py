"""Meshcat: none in a headless run that writes no replay, a silent one for a replay, a live
view that shows the arm while the replay records, and ``--meshcat`` serving after the run.

The replay itself, in a browser, is test_replay_browser.py's.
"""

import base64
import logging
import os
import re
import signal
import struct
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import cv2
import msgpack
import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform

import grinding.diagrams.meshcat_view as meshcat_view
from grinding.apps import sim as sim_app
from grinding.config import LoadScenario
from grinding.diagrams.meshcat_view import (
    CameraPose,
    LocalMeshcat,
    SaveReplay,
    StartReplayRecording,
)
from grinding.evaluation.run import RunScenario
from grinding.model.aruco_marker import DetectMarkerIds
from grinding.model.cell_model import MARKER_VISUAL_NAME, MakeArmModel, WallFacePose

ROOT = Path(__file__).resolve().parents[2]
LINK7 = "/drake/illustration/arm/lwr4plus/lwr_link_7"


def _Transform(meshcat: Meshcat, path: str) -> np.ndarray | None:
    """The 4x4 transform the server holds for ``path`` (what a browser is sent), or None."""
    packed = meshcat._GetPackedTransform(path)
    if not packed:
        return None
    start = packed.index(b"matrix") + len(b"matrix") + 3  # msgpack: array16 of 16
    values = [struct.unpack(">d", packed[start + 9 * i + 1:start + 9 * i + 9])[0]
              for i in range(16)]
    return np.array(values).reshape(4, 4).T  # three.js: column-major


@pytest.mark.slow
def test_a_headless_run_without_replay_makes_no_meshcat(tmp_path, monkeypatch, capsys):
    def no_meshcat(*args, **kwargs):
        raise AssertionError("a Meshcat was made")

    monkeypatch.setattr(meshcat_view, "Meshcat", no_meshcat)
    code = sim_app.main(["--scenario-name", "Short", "--quiet", "--no-replay",
                         "--duration", "0.05", "--out", str(tmp_path)])
    assert code == 1
    captured = capsys.readouterr()
    assert "Meshcat" not in captured.err + captured.out
    assert not (tmp_path / "replay.html").exists()


def test_only_meshcat_view_makes_a_meshcat():
    """Every Meshcat of the package is LocalMeshcat's (on localhost, silent)."""
    makers = []
    for path in [*ROOT.glob("grinding/**/*.py"), *ROOT.glob("diagrams/*.py")]:
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if re.search(r"\bMeshcat\(", line) and not line.lstrip().startswith("#"):
                makers.append((path.relative_to(ROOT).as_posix(), number))
    assert [p for p, _ in makers] == ["diagrams/meshcat_view.py"], makers


def test_local_meshcat_is_silent_and_on_localhost(caplog):
    caplog.set_level(logging.INFO, logger="drake")
    meshcat = LocalMeshcat()
    assert meshcat.web_url().startswith("http://localhost:")
    assert not [r for r in caplog.records if "listening" in r.getMessage()]
    Meshcat()  # the check can fail: a plain Meshcat says where it listens
    assert [r for r in caplog.records if "listening" in r.getMessage()]


def _ReplayObjects(html: str) -> dict[str, dict]:
    """The objects a replay page sets, by scene path: its embedded msgpack commands decoded."""
    objects = {}
    for blob in re.findall(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)', html):
        command = msgpack.unpackb(base64.b64decode(blob), raw=False, strict_map_key=False)
        if command.get("type") == "set_object":
            objects[command["path"]] = command["object"]
    return objects


def test_a_replay_run_writes_its_replay_silently(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="drake")
    s = LoadScenario(name="Short", overrides=["camera.enabled=false"])
    RunScenario(s, out_dir=tmp_path, figures=False, progress=False, duration_s=0.1)
    html = (tmp_path / "replay.html").read_text()
    assert len(html) > 100_000
    assert not [r for r in caplog.records if "Meshcat" in r.getMessage()]
    # The ArUco marker is in the replay, as a mesh carrying its texture.
    objects = _ReplayObjects(html)
    marker = [p for p in objects if p.endswith(f"/{MARKER_VISUAL_NAME}")]
    assert marker, sorted(objects)
    mesh = objects[marker[0]]["object"]
    assert mesh["format"] == "obj" and "map_Kd marker.png" in mesh["mtl_library"]
    texture = mesh["resources"]["marker.png"]
    assert texture.startswith("data:image/png;base64,")
    image = cv2.imdecode(np.frombuffer(base64.b64decode(texture.split(",", 1)[1]), np.uint8),
                         cv2.IMREAD_GRAYSCALE)
    assert DetectMarkerIds(image, s.wall.marker.dictionary) == [s.wall.marker.id]


def test_without_live_updates_the_live_view_would_collapse():
    """Why a watched run records with live updates: without, the browser gets no pose."""
    X = RigidTransform([0.1, 0.2, 0.3])
    for live, expected in ((False, None), (True, X.GetAsMatrix4())):
        meshcat = LocalMeshcat()
        StartReplayRecording(meshcat, live)
        meshcat.SetTransform("/link", X, 0.5)
        got = _Transform(meshcat, "/link")
        assert got is None if expected is None else np.allclose(got, expected), (live, got)
        SaveReplay(meshcat, None)


def test_a_watched_run_shows_the_arm_while_it_records(tmp_path):
    s = LoadScenario(name="Short", overrides=["camera.enabled=false"])
    meshcat = LocalMeshcat()
    _, log = RunScenario(s, out_dir=tmp_path, meshcat=meshcat, figures=False, progress=False,
                         duration_s=0.1)
    assert (tmp_path / "replay.html").is_file()
    # The live view's last pose of link 7 is the arm's at the end of the run.
    plant, h = MakeArmModel(s)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, log["q"][-1])
    X_WL7 = plant.GetBodyByName("lwr_link_7", h.arm).EvalPoseInWorld(context)
    got = _Transform(meshcat, LINK7)
    assert got is not None
    np.testing.assert_allclose(got[:3, 3], X_WL7.translation(), atol=2e-3)
    np.testing.assert_allclose(got[:3, :3], X_WL7.rotation().matrix(), atol=2e-3)


def test_the_camera_looks_at_the_first_waypoint_from_the_side():
    for name in ("Paper", "TiltedWall", "Short"):
        s = LoadScenario(name=name)
        camera, target = CameraPose(s)
        X_WP = WallFacePose(s.wall)
        x, y = s.task.waypoints_m[0]
        np.testing.assert_allclose(target, X_WP.multiply([x, y, 0.0]))
        offset = camera - target
        n_W = X_WP.rotation().matrix()[:, 2]
        assert 0.3 < offset @ n_W < 0.6  # in front of the wall, on the robot's side
        assert 0.8 < np.linalg.norm(offset) < 1.1 and offset[2] > 0.1  # near, above
        # From the side: the gap between the disc and the wall is in view.
        assert np.linalg.norm(offset - (offset @ n_W) * n_W) > 0.6


def _Start(*extra: str, out: Path, sigint=signal.default_int_handler) -> subprocess.Popen:
    argv = [sys.executable, "-m", "grinding", "--scenario-name", "Short", "--quiet",
            "--no-replay", "--duration", "0.05", "--out", str(out), *extra]
    # faulthandler: a process that does not exit is sent SIGABRT (_Wait) and
    # prints where each of its threads is. A SIGINT ignored here (pytest run
    # in the background of a script) would be inherited: the child gets the
    # default disposition, as from a terminal.
    previous = signal.signal(signal.SIGINT, sigint)
    try:
        return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env={**os.environ, "PYTHONFAULTHANDLER": "1"})
    finally:
        signal.signal(signal.SIGINT, previous)


def _Wait(process: subprocess.Popen, timeout_s: float) -> int:
    """The process's exit code; if it is still running after ``timeout_s``, why, and fail."""
    try:
        return process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGABRT)
        _, err = process.communicate(timeout=30)
        raise AssertionError(
            f"still running after {timeout_s} s; its threads:\n{err[-6000:]}") from None


def _ReadUntil(stream, pattern: str, timeout_s: float = 120) -> re.Match:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = stream.readline()
        if not line:
            break
        match = re.search(pattern, line)
        if match:
            return match
    raise AssertionError(f"no line matching {pattern!r}")


@pytest.mark.slow
def test_meshcat_serves_after_the_run_until_ctrl_c(tmp_path):
    process = _Start("--meshcat", out=tmp_path)
    try:
        url = _ReadUntil(process.stderr, r"Meshcat: serving the run at (http://\S+) until "
                         r"Ctrl-C").group(1)
        assert (tmp_path / "metrics.json").is_file()  # the run is over
        with urllib.request.urlopen(url, timeout=10) as response:
            assert response.status == 200 and b"meshcat" in response.read().lower()
        time.sleep(1.0)
        assert process.poll() is None  # still serving
        process.send_signal(signal.SIGINT)
        assert _Wait(process, 60) == 1  # the run's own code: 0.05 s is not the path
    finally:
        if process.poll() is None:
            process.kill()


@pytest.mark.slow
def test_meshcat_serving_ends_on_sigterm_and_says_when_ctrl_c_is_ignored(tmp_path):
    # Started with SIGINT ignored (as from a script's background), Ctrl-C cannot stop it.
    process = _Start("--meshcat", out=tmp_path, sigint=signal.SIG_IGN)
    try:
        _ReadUntil(process.stderr, r"Meshcat: serving the run at http://\S+ until Ctrl-C "
                   r"\(this process ignores Ctrl-C, as its parent asked: stop it with SIGTERM\)")
        process.send_signal(signal.SIGTERM)
        assert _Wait(process, 60) == 1  # ended as by Ctrl-C: the run's own code
    finally:
        if process.poll() is None:
            process.kill()


@pytest.mark.slow
def test_meshcat_wait_serves_for_that_long(tmp_path):
    process = _Start("--meshcat-wait", "1.5", out=tmp_path)
    try:
        _ReadUntil(process.stderr, r"Meshcat: serving the run at http://\S+ for 1.5 s")
        served = time.monotonic()
        assert _Wait(process, 30) == 1
        assert time.monotonic() - served > 1.0
    finally:
        if process.poll() is None:
            process.kill()


@pytest.mark.parametrize("wait", ["nan", "-1"])
def test_meshcat_wait_must_be_a_time(wait, capsys):
    assert sim_app.main(["--scenario-name", "Short", "--meshcat-wait", wait]) == 2
    assert "--meshcat-wait" in capsys.readouterr().err
