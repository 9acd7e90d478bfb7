"""grinding-sweep (grinding.apps.sweep): its options checked before anything runs or is
written (the studies themselves: tests/evaluation/test_studies.py)."""

import pytest

from grinding.apps.sweep import main

SPEC = "scenario_name: Short\ngrid: {task.force_N: [60]}\n"


@pytest.mark.parametrize("options, message", [
    (["--workers", "0"], "--workers must be >= 1, got 0"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "a --scheduler has its own"),
    (["--resume", "--overwrite"], "exclude each other"),
    (["--resume", "--report-only"], "exclude each other"),
    (["--heartbeat-timeout", "0"], "--heartbeat-timeout must be > 0"),
    (["--heartbeat-timeout", "nan"], "--heartbeat-timeout must be > 0"),
    (["--report-only"], "--report-only: no "),
])
def test_a_bad_option_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, options, message):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out), *options]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("grinding-sweep: error: ") and message in err[0]
    assert not out.exists()
