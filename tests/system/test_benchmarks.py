"""Every benchmark script runs: each one's ``--smoke`` (a few seconds, into a temporary
folder), so that none can rot between the regenerations of its report.

The smoke runs assert nothing about timing (the scripts measure it, on the machine
they run on); they must run to their end and write their report where they say.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
# (script, seconds it may take, slow: longer than a few seconds)
SCRIPTS = [
    ("camera_cost.py", 300, False),
    ("removal_cost.py", 300, True),
    ("process_report.py", 300, True),
    ("soak.py", 600, True),
    ("hardware_latency.py", 900, True),
    ("quick_start_times.py", 120, True),
]


def test_every_benchmark_script_has_a_smoke_run():
    listed = {name for name, _, _ in SCRIPTS}
    assert {p.name for p in BENCHMARKS.glob("*.py")} == listed
    for name in listed:
        assert "--smoke" in (BENCHMARKS / name).read_text(), name


@pytest.mark.parametrize("name, timeout_s", [
    pytest.param(name, timeout, marks=[pytest.mark.slow] if slow else [], id=name)
    for name, timeout, slow in SCRIPTS])
@pytest.mark.slow
def test_the_smoke_run_reaches_its_end(name, timeout_s, tmp_path):
    env = {**os.environ, "TMPDIR": str(tmp_path), "MPLBACKEND": "Agg"}
    result = subprocess.run([sys.executable, str(BENCHMARKS / name), "--smoke"],
                            capture_output=True, text=True, timeout=timeout_s, env=env,
                            cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "Traceback" not in result.stderr, result.stderr[-3000:]
    written = re.findall(r"wrote (\S+)", result.stdout)
    for path in written:  # a report, written where it says, inside the temporary folder
        assert Path(path).is_file() and str(tmp_path) in path, path
    # The committed reports are not touched by a smoke run.
    assert not written or not any(str(BENCHMARKS) in path for path in written)
