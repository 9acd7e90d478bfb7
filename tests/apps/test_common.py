"""grinding.apps.common: what the console scripts share."""

import contextlib
import os
import re

import pytest

from grinding.apps.common import (
    DescribeFiles,
    FileTimes,
    HoldFolder,
    NewRunFolder,
    OneLineParser,
    WrittenSince,
)
from grinding.evaluation.folders import RUN_OUTPUTS


def test_a_parser_error_is_one_line_and_exit_2(capsys):
    parser = OneLineParser(prog="grinding-x")
    parser.add_argument("--n", type=int)
    with pytest.raises(SystemExit) as info:
        parser.parse_args(["--n", "many"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("grinding-x: error: argument --n") and err.count("\n") == 1


def test_a_run_is_described_in_its_order_with_the_figures_as_one_range():
    names = ["zeta.txt", "log.npz", "fig04_b.png", "metrics.json", "fig03_a.png", "fig12_c.png"]
    assert DescribeFiles(names) == ("metrics.json, log.npz, fig03_a.png .. fig12_c.png "
                                    "(3 figures), zeta.txt")
    assert DescribeFiles(["fig05.png"]) == "fig05.png"
    assert DescribeFiles([]) == "nothing"


def test_written_since_lists_the_new_and_the_changed_files(tmp_path):
    assert FileTimes(tmp_path / "none") == {}
    (tmp_path / "old.txt").write_text("a")
    (tmp_path / "same.txt").write_text("b")
    before = FileTimes(tmp_path)
    (tmp_path / "new.txt").write_text("c")
    os.utime(tmp_path / "old.txt", ns=(1, before["old.txt"] + 10**9))
    assert sorted(WrittenSince(tmp_path, before)) == ["new.txt", "old.txt"]


def test_a_new_run_folder_is_dated_under_runs():
    assert re.fullmatch(r"runs/sweep-\d{8}-\d{6}", NewRunFolder("sweep-").as_posix())


def test_holding_a_folder_with_an_earlier_run_is_refused_in_one_line(tmp_path, capsys):
    (tmp_path / "metrics.json").write_text("{}")
    with contextlib.ExitStack() as hold:
        assert HoldFolder("grinding-x", hold, tmp_path, RUN_OUTPUTS) is None
        err = capsys.readouterr().err
        assert err.startswith("grinding-x: error: ") and err.count("\n") == 1
        held = HoldFolder("grinding-x", hold, tmp_path, RUN_OUTPUTS, existing="remove")
        assert held is not None and held.path == tmp_path
        assert not (tmp_path / "metrics.json").exists()
