"""grinding-replay (grinding.apps.replay): a run's LCM log through the controller again."""

import json

import lcm
import pytest

from grinding.apps import replay as replay_app
from grinding.apps.replay import main as replay_main
from grinding.config import LoadScenario, ScenarioError


def test_replay_refuses_bad_input(tmp_path, capsys):
    assert replay_main([str(tmp_path / "missing.log")]) == 2
    assert "no LCM log" in capsys.readouterr().err
    log = tmp_path / "lcm.log"
    lcm.EventLog(str(log), "w").close()
    assert replay_main([str(log)]) == 2  # no scenario.yaml beside it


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
