"""grinding.hardware.lcm_log: every message of a bus to an LCM log, and back."""

import pytest
from pydrake.lcm import DrakeLcm

from grinding.config import LoadScenario
from grinding.hardware.lcm_log import LcmLogRecorder, ReadLcmLog, StartRunRecording


def test_a_recorded_bus_reads_back_in_order_and_stops_at_close(tmp_path):
    lcm = DrakeLcm("memq://")
    recorder = LcmLogRecorder(lcm, tmp_path / "sub" / "bus.log")
    lcm.Publish("A", b"one")
    lcm.Publish("B", b"two")
    lcm.Publish("A", b"three")
    lcm.HandleSubscriptions(0)
    recorder.Close()
    lcm.Publish("A", b"after")
    lcm.HandleSubscriptions(0)
    assert recorder.count == 3 and recorder.counts == {"A": 2, "B": 1}
    events = list(ReadLcmLog(tmp_path / "sub" / "bus.log"))
    assert [(channel, bytes(data)) for _, channel, data in events] == [
        ("A", b"one"), ("B", b"two"), ("A", b"three")]
    times = [t for t, _, _ in events]
    assert times == sorted(times) and times[0] > 1e15  # microseconds since 1970
    recorder.Close()  # twice is harmless


def test_reading_a_missing_log_fails_naming_it(tmp_path):
    with pytest.raises(FileNotFoundError, match="no LCM log at .*none.log"):
        list(ReadLcmLog(tmp_path / "none.log"))


def test_a_runs_recording_writes_its_scenario_and_its_log(tmp_path):
    lcm = DrakeLcm("memq://")
    assert StartRunRecording(lcm, None, LoadScenario()) is None
    recorder = StartRunRecording(lcm, tmp_path / "run", LoadScenario(name="Short"), "Short")
    lcm.Publish("X", b"1")
    lcm.HandleSubscriptions(0)
    recorder.Close()
    assert (tmp_path / "run" / "scenario.yaml").read_text().count("\nShort:") == 1
    assert [c for _, c, _ in ReadLcmLog(tmp_path / "run" / "lcm.log")] == ["X"]
