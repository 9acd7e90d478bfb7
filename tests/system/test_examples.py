"""Every script in examples/ runs, as a user runs it, on short durations.

Each example is run as ``python examples/NAME.py`` in a subprocess (the
installed package, nothing of tests/ on the path) and its output checked for
what it claims to show; ``meshcat_live`` runs in-process, so the test can
drive its Meshcat: the sliders exist and feed the controller, and a click on
Stop, sent over Meshcat's websocket as a browser sends it, ends the run
early. Each check would fail if the example printed nothing or the wrong
signal.
"""

import base64
import importlib.util
import os
import re
import shutil
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
NAMES = ("closed_loop", "meshcat_live", "one_block", "swap_controllers", "custom_force_law",
         "camera_distance", "inject_faults", "lcm_hardware", "replay_log", "show_diagram")


def _Run(name: str, *args: str, env: dict | None = None, cwd: Path | None = None,
         check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run([sys.executable, str(EXAMPLES / f"{name}.py"), *args],
                            capture_output=True, text=True, timeout=300, env=env,
                            cwd=cwd or ROOT)
    if check:
        assert result.returncode == 0, result.stdout + result.stderr
    return result


def _Table(stdout: str, first: str) -> list[dict]:
    """The rows of the whitespace table whose header starts with ``first``."""
    lines = stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.split()[:1] == [first])
    header = lines[start].split()
    rows = []
    for line in lines[start + 1:]:
        cells = line.split()
        if len(cells) != len(header):
            break
        try:
            rows.append(dict(zip(header, map(float, cells), strict=True)))
        except ValueError:
            break
    return rows


def test_every_example_has_a_docstring_with_its_command_and_a_test():
    scripts = sorted(p.stem for p in EXAMPLES.glob("*.py"))
    assert scripts == sorted(NAMES)
    assert not (EXAMPLES / "__init__.py").exists()  # scripts, not a package
    for name in NAMES:
        text = (EXAMPLES / f"{name}.py").read_text()
        assert text.startswith('"""'), name
        assert f".venv/bin/python examples/{name}.py" in text, name
        assert f"def test_{name}" in Path(__file__).read_text(), name


@pytest.mark.slow
def test_closed_loop():
    # Past the touch-down (about 6.4 s on Short): the true contact force rises.
    rows = _Table(_Run("closed_loop", "--duration", "6.8", "--every", "0.4").stdout, "t_s")
    assert [r["t_s"] for r in rows] == pytest.approx(np.arange(0.4, 6.81, 0.4))
    assert all(r["contact_N"] == 0.0 for r in rows if r["t_s"] < 6.0)  # free space
    last = rows[-1]
    assert last["contact_N"] > 5.0 and last["F_d_N"] > 5.0
    assert abs(last["F_normal_N"] - last["contact_N"]) < 15.0  # the F/T sees it


@pytest.mark.slow
def test_one_block():
    rows = _Table(_Run("one_block", "--duration", "2.5", "--every", "0.25").stdout, "t_s")
    by_t = {round(r["t_s"], 2): r for r in rows}
    # Short: F_final 80 N over a 1 s ramp from the touch force F_0, from t_impact (1 s: the
    # touch is dated no earlier, t_contact is 0.98 s); F_filtered 60 N.
    from grinding import LoadScenario
    from grinding.config.scenario import TouchForce

    F_0 = TouchForce(LoadScenario(name="Short"))
    assert F_0 > 0.0
    assert by_t[0.5]["F_d_N"] == 0.0 and by_t[1.0]["F_d_N"] == 0.0
    assert by_t[1.5]["F_d_N"] == pytest.approx(F_0 + (80.0 - F_0) * 0.5)
    assert by_t[2.5]["F_d_N"] == pytest.approx(80.0)
    assert by_t[2.5]["F_cmd_N"] > 80.0  # pressing harder: 60 N felt, 80 N wanted
    slow = _Table(_Run("one_block", "--block", "trajectory", "--duration", "2", "--every", "1",
                       "--speed", "0.5").stdout, "t_s")
    full = _Table(_Run("one_block", "--block", "trajectory", "--duration", "2", "--every",
                       "1").stdout, "t_s")
    assert slow[-1]["speed_mm_s"] == pytest.approx(0.5 * full[-1]["speed_mm_s"], rel=1e-6)


@pytest.mark.slow
def test_swap_controllers():
    out = _Run("swap_controllers", "--duration", "0.5").stdout
    lines = [line.split() for line in out.splitlines()[1:]]
    assert [cells[0] for cells in lines] == ["smooth", "hard-switch", "impedance", "admittance"]
    assert all("before the path's end" in line for line in out.splitlines()[1:])


@pytest.mark.slow
def test_custom_force_law():
    out = _Run("custom_force_law", "--duration", "0.6", "--every", "0.2").stdout
    assert "force_loop: SoftStartForceLaw" in out
    rows = _Table(out, "t_s")
    assert len(rows) == 3 and all(r["F_d_N"] == 0.0 for r in rows)  # before the impact


def test_camera_distance():
    out = _Run("camera_distance", "--duration", "0.5", "--every", "0.25").stdout
    rows = _Table(out, "t_s")
    assert len(rows) == 2 and all(r["valid"] == 1 for r in rows)
    for r in rows:  # the camera's D_wall within 2 mm of the truth, 80 mm out
        assert 60.0 < r["D_wall_true_mm"] < 85.0
        assert abs(r["D_wall_cam_mm"] - r["D_wall_true_mm"]) < 2.0
    assert "error over 2 valid samples" in out


def test_inject_faults():
    out = _Run("inject_faults", "--duration", "3").stdout
    # The spikes never trip the supervisor (median of three); the NaN in q does, and holds.
    assert "fault: ft_spikes" in out and "fault: measurement_nan" in out
    assert re.search(r"peak \|raw F/T normal force\| (4\d\d|5\d\d)\.\d N", out), out
    assert re.findall(r"trip '(\w+)' at ([\d.]+) s -> (\w+)", out) == [
        ("non_finite", "2.000", "hold")]
    assert "every command sent finite: True" in out
    assert "run ended at 2.500 s of 3 s" in out  # safety.stop_after_s after the trip


@pytest.mark.slow
def test_lcm_hardware():
    out = _Run("lcm_hardware", "--duration", "0.4").stdout
    assert "LCM memq://" in out
    # 0.4 s at the 2 ms FRI cycle: every status answered, nothing lost.
    assert re.search(r"controller: 200 statuses heard, 200 commands sent", out), out
    assert re.search(r"bridge: 200 replies, 0 lost packets", out), out
    # A real arm needs a bus the bridge shares: memq is refused, one line, exit 2.
    refused = _Run("lcm_hardware", "--arm", "--lcm-url", "memq://", check=False)
    assert refused.returncode == 2
    assert refused.stderr.strip().count("\n") == 0 and "hardware.lcm_url" in refused.stderr


@pytest.mark.slow
def test_replay_log(tmp_path):
    from grinding import LoadScenario, RunScenario

    run = tmp_path / "run"
    RunScenario(LoadScenario(name="Short"), out_dir=run, duration_s=6.8, replay=False,
                figures=False, progress=False)
    out = _Run("replay_log", str(run), "--plot", str(tmp_path / "force.png"),
               "--figures", str(tmp_path / "figures")).stdout
    assert "3400 samples" in out and "first_contact_time_s" in out
    rows = _Table(out, "t_s")
    assert rows and rows[0]["contact_N"] == 0.0 and rows[-1]["contact_N"] > 5.0
    assert (tmp_path / "force.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(list((tmp_path / "figures").glob("fig*.png"))) == 10  # Figs. 3-11 and 12
    missing = _Run("replay_log", str(tmp_path / "nothing"), check=False)
    assert missing.returncode == 2 and "no log.npz" in missing.stderr


def test_show_diagram_without_graphviz_writes_the_dot_file(tmp_path):
    env = {**os.environ, "PATH": str(tmp_path)}  # no dot on this PATH
    out = _Run("show_diagram", "--out", str(tmp_path / "loop.svg"), env=env).stdout
    assert "not installed" in out
    text = (tmp_path / "loop.dot").read_text()
    assert text.startswith("digraph") and "name=controller" in text and "name=station" in text
    assert not (tmp_path / "loop.svg").exists()


@pytest.mark.skipif(shutil.which("dot") is None,
                    reason="graphviz's dot is not installed: sudo apt-get install -y graphviz")
def test_show_diagram_writes_the_svg(tmp_path):
    _Run("show_diagram", "--system", "controller", "--out", str(tmp_path / "c.svg"))
    svg = (tmp_path / "c.svg").read_text()
    assert "<svg" in svg and "force_loop" in svg and "joint_torque_command" in svg


# --- meshcat_live, in-process ---------------------------------------------------


class _Browser:
    """Meshcat's websocket as a browser uses it (the standard library only): it reads the
    server's messages and sends the controls' msgpack messages {type, name[, value]}."""

    def __init__(self, ws_url: str):
        url = urlparse(ws_url)
        self._socket = socket.create_connection((url.hostname, url.port), timeout=30)
        key = base64.b64encode(os.urandom(16)).decode()
        self._socket.sendall((
            f"GET / HTTP/1.1\r\nHost: {url.hostname}:{url.port}\r\n"
            "Upgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
        reply = b""
        while b"\r\n\r\n" not in reply:
            reply += self._socket.recv(1)
        assert reply.startswith(b"HTTP/1.1 101"), reply[:80]

    def _Read(self, n: int) -> bytes:
        data = b""
        while len(data) < n:
            chunk = self._socket.recv(n - len(data))
            assert chunk, "Meshcat closed the websocket"
            data += chunk
        return data

    def WaitFor(self, text: str) -> None:
        """Reads the server's frames until one holds ``text`` (e.g. a control's name)."""
        while True:
            head = self._Read(2)
            n = head[1] & 0x7F
            if n == 126:
                n = int.from_bytes(self._Read(2), "big")
            elif n == 127:
                n = int.from_bytes(self._Read(8), "big")
            if text.encode() in self._Read(n):
                return

    def Send(self, kind: str, name: str, value: float | None = None) -> None:
        def Str(text: str) -> bytes:  # a msgpack fixstr
            data = text.encode()
            assert len(data) < 32
            return bytes([0xA0 | len(data)]) + data

        entries = Str("type") + Str(kind) + Str("name") + Str(name)
        if value is not None:  # a msgpack float 64
            entries += Str("value") + b"\xcb" + struct.pack(">d", value)
        payload = bytes([0x80 | (2 if value is None else 3)]) + entries
        mask = os.urandom(4)
        self._socket.sendall(bytes([0x82, 0x80 | len(payload)]) + mask + bytes(
            b ^ mask[i % 4] for i, b in enumerate(payload)))

    def Close(self) -> None:
        self._socket.close()


def _LoadExample(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_meshcat_live(capsys):
    from grinding.diagrams.meshcat_view import LocalMeshcat

    live = _LoadExample("meshcat_live")
    meshcat = LocalMeshcat()
    assert urlparse(meshcat.web_url()).hostname == "localhost"
    # A short run to its end: the sliders and the button exist, at the scenario's values.
    args = live.Parser().parse_args(["--duration", "0.3", "--no-realtime", "--exit"])
    result = live.Run(args, meshcat)
    assert not result.stopped and result.end_s == pytest.approx(0.3)
    assert set(meshcat.GetSliderNames()) == {live.FORCE_SLIDER, live.SPEED_SLIDER}
    assert meshcat.GetButtonNames() == [live.STOP_BUTTON]
    assert (result.force_target_N, result.speed_scale) == (80.0, 1.0)
    meshcat.DeleteAddedControls()

    # A long run, its sliders moved and then stopped from "a browser" (Meshcat's own
    # calls belong to the thread that made it: the browser is the websocket).
    browser = _Browser(meshcat.ws_url())

    def Operator():
        browser.WaitFor(live.STOP_BUTTON)  # the controls are up: the run has started
        browser.Send("slider", live.FORCE_SLIDER, 50.0)
        browser.Send("slider", live.SPEED_SLIDER, 0.5)
        time.sleep(0.5)
        browser.Send("button", live.STOP_BUTTON)
        time.sleep(0.5)  # let the server read it before the connection goes

    operator = threading.Thread(target=Operator, daemon=True)
    operator.start()
    args = live.Parser().parse_args(["--duration", "30", "--no-realtime", "--exit"])
    result = live.Run(args, meshcat)
    operator.join(timeout=10)
    browser.Close()
    assert result.stopped and result.end_s < 30.0
    assert (result.force_target_N, result.speed_scale) == (50.0, 0.5)  # read by the loop
    assert "stopped by the Stop button" in capsys.readouterr().out
