"""grinding.config.loading: strict keys, typed values, --set overrides, the file's names."""

import textwrap

import pytest

from grinding.config import DEFAULT_SCENARIO_FILE, LoadScenario, ScenarioError


def test_override_sets_nested_fields():
    s = LoadScenario(overrides=["gains.K_Pr=500", "wall.marker.id=3", "plant.time_step=0.002"])
    assert s.gains.K_Pr == 500.0 and s.wall.marker.id == 3 and s.plant.time_step == 0.002


@pytest.mark.parametrize("kwargs, field", [
    (dict(text="gains: {K_Pr: 5, KPF: 1}"), "gains.KPF"),
    (dict(text="tool: {spindle_rmp: 100}"), "tool.spindle_rmp"),
    (dict(overrides=["wall.markr.id=3"]), "wall.markr"),
    (dict(overrides=["plant.time_stepp=0.002"]), "plant.time_stepp"),
])
def test_misspelled_key_is_an_error_naming_it(kwargs, field):
    with pytest.raises(ScenarioError, match=f"'{field}'"):
        LoadScenario(**kwargs)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ScenarioError, match="not found"):
        LoadScenario(tmp_path / "none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("Paper: {gains: [1, 2\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        LoadScenario(bad)
    ok = tmp_path / "ok.yaml"
    ok.write_text(textwrap.dedent("""
        Mine:
          gains: {K_Pr: 800.0}
        Yours:
          gains: {K_Pr: 900.0}
    """))
    with pytest.raises(ScenarioError, match="'Paper' not found.*Mine, Yours"):
        LoadScenario(ok)
    assert LoadScenario(ok, name="Mine").gains.K_Pr == 800.0
    # A file of one scenario (a run's scenario.yaml) needs no name.
    one = tmp_path / "one.yaml"
    one.write_text("Mine:\n  gains: {K_Pr: 800.0}\n")
    assert LoadScenario(one).gains.K_Pr == 800.0
    with pytest.raises(ScenarioError, match="'Paper' not found.*Mine"):
        LoadScenario(one, name="Paper")


def test_default_file_exists():
    assert DEFAULT_SCENARIO_FILE.is_file()


@pytest.mark.parametrize("text, value", [
    ("1e5", 1e5), ("1.0e5", 1e5), ("1E-3", 1e-3), ("-2.5e-4", -2.5e-4), ("1.0e+5", 1e5),
    ("2000000", 2e6), ("2.5", 2.5)])
def test_floats_as_users_write_them(text, value):
    s = LoadScenario(overrides=[f"wall.hydroelastic_modulus_Pa={abs(value)}",
                                f"wall_deviation.normal_offset_m={text}"])
    assert s.wall_deviation.normal_offset_m == pytest.approx(value)
    assert isinstance(s.wall_deviation.normal_offset_m, float)


def test_floats_in_a_scenario_file(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("Mine:\n  wall:\n    hydroelastic_modulus_Pa: 1e5\n  task:\n    force_N: 6E1\n")
    s = LoadScenario(path, name="Mine")
    assert s.wall.hydroelastic_modulus_Pa == 1e5 and s.task.force_N == 60.0


def test_a_word_is_still_not_a_float():
    with pytest.raises(ScenarioError, match="task.force_N.*expected float"):
        LoadScenario(overrides=["task.force_N=1e5x"])


def test_a_written_scenario_loads_back_equal_and_names_its_one_scenario(tmp_path):
    from grinding.config import WriteScenario
    from grinding.config.loading import DefaultScenarioName, ScenarioNames

    scenario = LoadScenario(name="Short", overrides=["task.force_N=55"])
    path = tmp_path / "deep" / "scenario.yaml"
    WriteScenario(path, scenario, "Mine")
    assert ScenarioNames(path) == ["Mine"]
    assert DefaultScenarioName(ScenarioNames(path)) == "Mine"  # a file's only one
    again = LoadScenario(path)
    from pydrake.common.yaml import yaml_dump_typed  # Drake's configs have no ==

    assert yaml_dump_typed(again) == yaml_dump_typed(scenario) and again.task.force_N == 55.0
    assert again.task == scenario.task and again.safety == scenario.safety


def test_the_default_name_is_paper_among_several_and_names_of_an_unreadable_file(tmp_path):
    from grinding.config.loading import DefaultScenarioName, ScenarioNames

    assert DefaultScenarioName(["A", "B"]) == "Paper"
    assert ScenarioNames(tmp_path / "missing.yaml") == []
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    assert ScenarioNames(tmp_path / "list.yaml") == []
    assert "Paper" in ScenarioNames() and "Short" in ScenarioNames()
