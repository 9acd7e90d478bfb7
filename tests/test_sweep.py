"""grinding-sweep: a study's points on a Dask LocalCluster, one results.csv row each."""

import csv

import pytest

from grinding.apps.sweep import main
from grinding.config import ScenarioError
from grinding.evaluation.sweep import LoadSweepSpec, SpecPoints, SweepSpec

SHORT = "scenario_name: Short\nset: ['camera.enabled=false']\nduration_s: 0.3\n"


def _Rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_a_two_point_grid_on_two_workers(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "grid:\n  task.force_N: [60, 80]\n")
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out), "--workers", "2"]) == 0
    rows = _Rows(out / "results.csv")
    assert [r["point"] for r in rows] == ["point-000", "point-001"]
    assert [r["task.force_N"] for r in rows] == ["60", "80"]
    for r in rows:
        # A 0.3 s run cannot finish the path: exit 1, with its metrics.
        assert r["exit_code"] == "1" and not r["error"]
        assert float(r["sim_time_s"]) == pytest.approx(0.3)
        for key in ("free_space_error_max_mm", "realtime_factor", "completed", "failure"):
            assert key in r
        assert (out / r["point"] / "metrics.json").is_file()
    assert (out / "spec.yaml").is_file()


def test_a_failing_point_is_a_row_with_its_error(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "points:\n  - ['task.force_N=70']\n  - ['gains.K_Pr=-1']\n")
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out), "--workers", "2"]) == 0
    good, bad = _Rows(out / "results.csv")
    assert good["exit_code"] == "1" and good["set"] == "task.force_N=70"
    assert bad["exit_code"] == "2"
    assert "gains.K_Pr" in bad["error"]
    report = (out / "results.md").read_text()
    assert "refused at load" in report and "gains.K_Pr" in report


def test_spec_points_are_the_grids_product():
    spec = SweepSpec(scenario_name="Short", grid={"a.b": [1, 2], "c": [[0, 1], "x"]})
    points = SpecPoints(spec)
    assert [p.sets for p in points] == [["a.b=1", "c=[0, 1]"], ["a.b=1", "c=x"],
                                        ["a.b=2", "c=[0, 1]"], ["a.b=2", "c=x"]]
    assert points[1].values == {"a.b": 1, "c": "x"}


@pytest.mark.parametrize("text, field", [
    ("scenario_name: Short\ngrid: {a: [1]}\npoints: [['a=1']]\n", "exactly one"),
    ("scenario_name: Short\n", "exactly one"),
    ("scenario_name: Short\ngridd: {a: [1]}\n", "gridd"),
    ("scenario_name: Short\ngrid: {a: []}\n", "grid"),
    ("scenario_name: Short\npoints: [a=1]\n", "points"),
    ("[1, 2]\n", "mapping"),
    ("scenario_name: Short\npoints: [['a=1']]\ncauses: {'a=2': 'x'}\n", "causes"),
    ("scenario_name: Short\ngrid: {a: [1]}\ncauses: {'a=1': 'x'}\n", "causes"),
])
def test_bad_specs_are_refused_naming_the_field(tmp_path, text, field):
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=field):
        LoadSweepSpec(path)


def test_bad_input_exits_2(tmp_path, capsys):
    assert main([str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o")]) == 2
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "grid: {task.force_N: [60]}\n")
    assert main([str(spec), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert all(line.startswith("grinding-sweep: error:") for line in err)


def test_the_report_lists_each_points_verdict_against_the_bounds():
    from grinding.evaluation.sweep import ReportMarkdown, Violations

    spec = SweepSpec(scenario_name="Short", grid={"task.force_N": [60, 80, 200]}, bounds={
        "force_error_max_N": {"max": 5.0}, "completed": {"equals": True}}, title="T")
    rows = [
        {"point": "point-000", "task.force_N": 60, "exit_code": 0, "force_error_max_N": 1.2,
         "completed": True},
        {"point": "point-001", "task.force_N": 80, "exit_code": 1, "force_error_max_N": 7.5,
         "completed": False},
        {"point": "point-002", "task.force_N": 200, "exit_code": 2,
         "error": "grinding-sim: error: scenario field 'task.force_N': too much"},
    ]
    assert Violations(rows[0], spec.bounds) == []
    # A value that rounds to its bound is shown with the digits that tell them apart.
    assert Violations({"force_error_max_N": 5.004, "completed": True}, spec.bounds) == [
        "force_error_max_N = 5.004 > 5"]
    assert Violations(rows[1], spec.bounds) == ["force_error_max_N = 7.5 > 5",
                                                "completed = False (needs True)"]
    text = ReportMarkdown(spec, rows, "grinding-sweep spec.yaml")
    assert "3 points: 1 meet every bound, 1 refused at load" in text
    lines = [line for line in text.splitlines() if line.startswith("| point-")]
    assert lines[0].endswith("| meets the bounds |")
    assert "misses: force_error_max_N = 7.5 > 5" in lines[1]
    assert "refused at load" in lines[2] and "task.force_N" in lines[2]


def test_a_python_that_dies_on_start_is_a_failure_not_an_incomplete_run(tmp_path, monkeypatch):
    # Exit 1 without a metrics.json (an import error, a venv replaced under the
    # study) must not pass for "ran and did not complete".
    import subprocess

    from grinding.evaluation import sweep

    def Dies(argv, **kwargs):
        return subprocess.CompletedProcess(argv, 1, "", "Traceback ...\nImportError: no grinding\n")

    monkeypatch.setattr(sweep.subprocess, "run", Dies)
    point = sweep.SweepPoint(name="point-000", sets=[], values={})
    row = sweep.RunPoint(point, str(tmp_path), "Short", None, [], False, False)
    assert row["exit_code"] == 1 and row["error"] == "ImportError: no grinding"
    assert "ImportError" in (tmp_path / "point-000" / "stderr.txt").read_text()
    assert sweep._Line(row, 1, 1, {}).endswith("failed: ImportError: no grinding")
    # grinding-sweep's count of points that failed to run (its exit code) agrees.
    assert sweep.FailedToRun(row)
    assert not sweep.FailedToRun({"exit_code": 2, "error": "scenario field 'task.force_N': ..."})
    assert not sweep.FailedToRun({"exit_code": 1, "error": None})


def test_a_results_csv_reads_back_typed_and_reports_the_same(tmp_path):
    from grinding.evaluation.sweep import ReadResultsCsv, ReportMarkdown, WriteResultsCsv

    rows = [{"point": "point-000", "task.force_N": 60, "exit_code": 0, "completed": True,
             "force_error_max_N": 1.25, "removal_uniformity": 0.2, "error": None},
            {"point": "point-001", "task.force_N": 80, "exit_code": 1, "completed": False,
             "force_error_max_N": 7.5, "removal_uniformity": 0.6, "error": None}]
    WriteResultsCsv(tmp_path / "results.csv", rows)
    again = ReadResultsCsv(tmp_path / "results.csv")
    assert again == rows
    spec = SweepSpec(grid={"task.force_N": [60, 80]}, bounds={"completed": {"equals": True}},
                     columns=["removal_uniformity"])
    text = ReportMarkdown(spec, again, "grinding-sweep spec.yaml", spec.columns)
    assert "| point | task.force_N | completed | removal_uniformity | verdict |" in text
    assert ReportMarkdown(spec, again, "x", spec.columns) == ReportMarkdown(
        spec, rows, "x", spec.columns)
    # A point list's empty set (the scenario as it is) reads back as an empty cell.
    listed = SweepSpec(points=[[], ["task.force_N=60"]], bounds={"completed": {"equals": True}})
    empty = [{"point": "point-000", "set": "", "exit_code": 0, "completed": True, "error": None}]
    WriteResultsCsv(tmp_path / "listed.csv", empty)
    text = ReportMarkdown(listed, ReadResultsCsv(tmp_path / "listed.csv"), "x")
    assert "| point-000 |  | True | meets the bounds |" in text


def test_a_spec_with_bad_columns_is_refused(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "grid: {task.force_N: [60]}\ncolumns: removal_uniformity\n")
    with pytest.raises(ScenarioError, match="'columns'"):
        LoadSweepSpec(spec)


def test_report_only_writes_the_report_again_from_the_csv(tmp_path):
    from grinding.evaluation.sweep import WriteResultsCsv

    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + "description: the first words\ngrid:\n  task.force_N: [60, 80]\n"
                    "bounds: {force_error_max_N: {max: 5.0}}\n")
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out), "--report-only"]) == 2  # nothing to report
    out.mkdir()
    WriteResultsCsv(out / "results.csv", [
        {"point": "point-000", "task.force_N": 60, "exit_code": 0, "error": None,
         "force_error_max_N": 1.0},
        {"point": "point-001", "task.force_N": 80, "exit_code": 1, "error": None,
         "force_error_max_N": 7.5}])
    spec.write_text(spec.read_text().replace("the first words", "the second words"))
    assert main([str(spec), "--out", str(out), "--report-only"]) == 0
    text = (out / "results.md").read_text()
    assert "the second words" in text and "--report-only" not in text
    assert "misses: force_error_max_N = 7.5 > 5" in text
    assert not (out / "point-000").exists()  # nothing ran


def test_a_miss_carries_its_stated_cause_and_the_report_counts_those_without():
    from grinding.evaluation.sweep import ReportMarkdown

    spec = SweepSpec(scenario_name="Short", points=[["a=1"], ["a=2"], ["a=3", "b=1"], ["a=4"]],
                     bounds={"force_error_max_N": {"max": 5.0}},
                     causes={"a=2": "the noise; a longer filter fixes it",
                             "a=3; b=1": "none any more", "a=4": "never shown"})
    rows = [{"point": f"point-00{i}", "set": "; ".join(p), "exit_code": 0,
             "force_error_max_N": e} for i, (p, e) in enumerate(zip(
                 spec.points, (7.0, 9.0, 1.0, 8.0), strict=True))]
    rows[3].update(exit_code=2, error="refused")
    text = ReportMarkdown(spec, rows, "x")
    lines = [line for line in text.splitlines() if line.startswith("| point-")]
    assert "Cause:" not in lines[0]  # a miss without a stated cause
    assert lines[1].endswith("force_error_max_N = 9 > 5. Cause: the noise; a longer filter "
                             "fixes it |")
    assert "meets the bounds (its stated cause is stale)" in lines[2]
    assert "Cause:" not in lines[3]  # refused at load: the refusal is the reason
    assert ("Of the 2 that miss, 1 have their cause (and the fix, where one was found) in the "
            "verdict, 1 not; 1 with a stated cause meet the bounds (the cause is stale).") in text
