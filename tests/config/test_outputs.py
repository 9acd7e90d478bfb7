"""Records that do not lie: atomic files, folders held by one run (grinding.config.outputs)."""

import os
import subprocess
import sys
import textwrap

import pytest

from grinding.config.outputs import (
    LOCK_FILE,
    AtomicPath,
    HeldFolder,
    Holder,
    HolderPid,
    OutputFolderError,
    Outputs,
    RunFolder,
    WaitForRelease,
    WriteText,
)
from grinding.evaluation.folders import RUN_OUTPUTS, SWEEP_OUTPUTS

# A process that holds a folder until it reads a line (and says so on stdout).
HOLDER = textwrap.dedent("""
    import sys
    from grinding.config.outputs import Outputs, RunFolder
    with RunFolder(sys.argv[1], Outputs(files=("x.txt",)), existing="keep"):
        print("held", flush=True)
        sys.stdin.readline()
""")


def _Temporaries(folder):
    return [p.name for p in folder.iterdir() if ".tmp-" in p.name]


def test_an_atomic_write_that_fails_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "metrics.json"
    WriteText(path, "old")
    for error in (RuntimeError("disk on fire"), KeyboardInterrupt()):
        with pytest.raises(type(error)), AtomicPath(path) as tmp:
            assert tmp.parent == tmp_path and tmp.name.startswith(".") and tmp.suffix == ".json"
            tmp.write_text("half a n")
            raise error
        assert path.read_text() == "old" and _Temporaries(tmp_path) == []
    WriteText(path, "new")
    assert path.read_text() == "new" and _Temporaries(tmp_path) == []


def test_a_folder_held_by_another_process_is_refused_at_once(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(tmp_path)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert HolderPid(tmp_path) == holder.pid
        with pytest.raises(OutputFolderError, match=(
                rf"--out {tmp_path}: another run is writing into it \(pid {holder.pid}: ")):
            RunFolder(tmp_path, RUN_OUTPUTS)
        assert not WaitForRelease(tmp_path, timeout_s=0.0)
    finally:
        holder.communicate("\n", timeout=60)
    # The kernel drops the lock with the process, whatever ends it.
    assert Holder(tmp_path) is None and WaitForRelease(tmp_path, timeout_s=0.0)
    with RunFolder(tmp_path, RUN_OUTPUTS) as folder:
        assert HolderPid(tmp_path) == os.getpid() and RunFolder.Held(tmp_path) is folder
        with pytest.raises(OutputFolderError, match="this process already writes into it"):
            RunFolder(tmp_path, RUN_OUTPUTS)
    assert Holder(tmp_path) is None and RunFolder.Held(tmp_path) is None


def test_a_killed_holder_releases_its_folder(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(tmp_path)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    holder.kill()
    holder.wait(timeout=60)
    assert Holder(tmp_path) is None
    RunFolder(tmp_path, RUN_OUTPUTS).Release()


def test_overwrite_removes_a_runs_files_and_only_those(tmp_path):
    sweep = tmp_path / "sweep"
    point = sweep / "point-000"
    (point / ".signals").mkdir(parents=True)
    for name in ("scenario.yaml", "metrics.json", "log.npz", "fig03_position.png",
                 "replay.html", ".log.tmp-12-0.npz", ".signals/controller.f64"):
        (point / name).write_text("an earlier run's")
    (point / LOCK_FILE).write_text("")
    (sweep / "results.csv").write_text("point\n")
    (sweep / "spec.yaml").write_text("{}")
    (sweep / "notes.txt").write_text("mine")  # the user's: stays
    (sweep / "point-001").mkdir()
    (sweep / "point-001" / "mine.txt").write_text("mine")  # keeps its folder
    with pytest.raises(OutputFolderError, match=r"holds an earlier run's files \(point-000/, "
                       r"point-001/, results.csv, spec.yaml\); pass --overwrite"):
        RunFolder(sweep, SWEEP_OUTPUTS)
    assert (point / "log.npz").is_file()  # a refusal removes nothing
    RunFolder(sweep, SWEEP_OUTPUTS, existing="keep").Release()
    assert (point / "log.npz").is_file()
    RunFolder(sweep, SWEEP_OUTPUTS, existing="remove").Release()
    assert sorted(p.name for p in sweep.iterdir()) == [LOCK_FILE, "notes.txt", "point-001"]
    assert [p.name for p in (sweep / "point-001").iterdir()] == ["mine.txt"]


@pytest.mark.parametrize("where, message", [
    ("/proc/grinding-nowhere", "cannot create the folder: No such file or directory"),
    ("/sys/kernel", "cannot write into the folder: Permission denied"),  # even for root
    ("file", "exists and is not a folder"),
])
def test_a_folder_that_cannot_be_written_is_one_line(tmp_path, where, message):
    (tmp_path / "file").write_text("")
    path = tmp_path / where if where == "file" else where
    with pytest.raises(OutputFolderError, match=message) as info:
        RunFolder(path, RUN_OUTPUTS, option="--runs")
    assert str(info.value).startswith(f"--runs {path}: ") and "\n" not in str(info.value)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_a_read_only_folder_is_refused(tmp_path):
    tmp_path.chmod(0o555)
    try:
        with pytest.raises(OutputFolderError, match="cannot write into the folder"):
            RunFolder(tmp_path, RUN_OUTPUTS)
    finally:
        tmp_path.chmod(0o755)


def test_held_folder_shares_this_processes_hold_or_takes_its_own(tmp_path):
    outputs = Outputs(files=("x.txt",))
    with RunFolder(tmp_path, outputs), HeldFolder(tmp_path, outputs) as inner:
        assert inner == tmp_path and HolderPid(tmp_path) == os.getpid()
    with HeldFolder(tmp_path, outputs) as own:
        assert own == tmp_path and HolderPid(tmp_path) == os.getpid()
    assert Holder(tmp_path) is None
    with HeldFolder(None, outputs) as none:
        assert none is None
