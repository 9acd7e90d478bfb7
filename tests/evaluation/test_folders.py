"""grinding.evaluation.folders: what makes a folder hold a tool's earlier outputs."""

from grinding.evaluation.folders import (
    ABLATION_OUTPUTS,
    BENCH_OUTPUTS,
    RUN_OUTPUTS,
    SWEEP_OUTPUTS,
    Joined,
)


def test_a_run_folder_holds_its_files_and_not_a_users(tmp_path):
    (tmp_path / "metrics.json").write_text("{}")
    (tmp_path / "fig03_force.png").write_bytes(b"")
    (tmp_path / "notes.txt").write_text("mine")
    assert sorted(p.name for p in RUN_OUTPUTS.Found(tmp_path)) == ["fig03_force.png",
                                                                  "metrics.json"]
    RUN_OUTPUTS.Remove(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_a_sweep_holds_its_points_run_files_and_not_a_bench_its_spec(tmp_path):
    point = tmp_path / "point-003"
    point.mkdir()
    (point / "log.npz").write_bytes(b"")
    (tmp_path / "spec.yaml").write_text("x: 1\n")
    assert {p.name for p in SWEEP_OUTPUTS.Found(tmp_path)} >= {"spec.yaml"}
    assert SWEEP_OUTPUTS.Found(tmp_path) and not BENCH_OUTPUTS.Found(tmp_path)


def test_joined_outputs_are_both_tools(tmp_path):
    both = Joined(BENCH_OUTPUTS, ABLATION_OUTPUTS)
    assert set(both.files) == set(BENCH_OUTPUTS.files) | set(ABLATION_OUTPUTS.files)
    assert both.folders == BENCH_OUTPUTS.folders + ABLATION_OUTPUTS.folders
    (tmp_path / "ablation.md").write_text("")
    assert not BENCH_OUTPUTS.Found(tmp_path) and both.Found(tmp_path)
