"""Scenario loading: strict keys, typed values, validation, named scenarios."""

import textwrap

import pytest

from grinding.config import DEFAULT_SCENARIO_FILE, LoadScenario, Scenario, ScenarioError
from grinding.model.kinematics import CheckPathReachable

NAMES = ["Paper", "TiltedWall", "NearWall", "Short"]


@pytest.mark.parametrize("name", NAMES)
def test_named_scenarios_load_and_are_reachable(name):
    s = LoadScenario(name=name)
    assert isinstance(s, Scenario)
    CheckPathReachable(s)


def test_paper_scenario_holds_the_papers_numbers():
    s = LoadScenario()
    assert s.task.force_N == 80.0
    assert (s.task.v_max_m_per_s, s.task.a_max_m_per_s2) == (0.015, 0.1)
    assert (s.ft_sensor.rate_hz, s.control.rate_hz) == (1000.0, 500.0)
    assert s.gains.filter_samples == 200
    g = s.gains
    assert (g.K_PF, g.K_Pr, g.K_Dr, g.k_i_Nm_per_rad, g.d_i) == (1.2, 1000.0, 60.0, 10.0, 1.0)
    assert s.tool.spindle_rpm == 11000.0 and s.tool.disc_diameter_m == 0.125


def test_variants_derive_from_paper():
    paper, tilted, near = (LoadScenario(name=n) for n in NAMES[:3])
    assert tilted.wall.pitch_deg == 5.0 and paper.wall.pitch_deg == 0.0
    assert near.wall.distance_m == pytest.approx(paper.wall.distance_m - 0.05)
    assert tilted.gains == paper.gains and near.task == paper.task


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


@pytest.mark.parametrize("override, field", [
    ("gains.K_Pr=-1000", "gains.K_Pr"),
    ("gains.K_Dr=0", "gains.K_Dr"),
    ("transition.S_f_final=1.0", "transition.S_f_final"),
    ("transition.S_f_final=0", "transition.S_f_final"),
    ("transition.D_final_m=0.06", "transition.D_final_m"),
    ("task.force_N=-80", "task.force_N"),
    ("task.waypoints_m=[[0.45,0.0]]", "task.waypoints_m[0]"),
    ("gains.K_Pr=fast", "gains.K_Pr"),
    ("robot.initial_q_deg=[0,0]", "robot.initial_q_deg"),
    ("robot.lock_mode=glued", "robot.lock_mode"),
    ("wall.hydroelastic=soft", "wall.hydroelastic"),
    ("plant.time_step=0.0015", "plant.time_step"),
    ("ft_sensor.rate_hz=0", "ft_sensor.rate_hz"),
    ("transition.contact_force_N=0.5", "transition.contact_force_N"),
    ("driver.dynamics=full", "driver.dynamics"),
    ("seed=-1", "seed"),
    ("seed=4294967296", "seed"),
    ("seed=1.5", "seed"),
])
def test_invalid_value_is_an_error_naming_the_field(override, field):
    with pytest.raises(ScenarioError, match=f"'{field.replace('[', '.').replace(']', '.')}"):
        LoadScenario(overrides=[override])


def test_unreachable_path_and_impossible_force_are_named():
    far = LoadScenario(overrides=["wall.distance_m=1.5"])
    with pytest.raises(ScenarioError, match="'task.waypoints_m.0.'.*reach"):
        CheckPathReachable(far)
    strong = LoadScenario(overrides=["task.force_N=3000"])
    with pytest.raises(ScenarioError, match="'task.force_N'.*joint"):
        CheckPathReachable(strong)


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
    """))
    with pytest.raises(ScenarioError, match="'Paper' not found.*Mine"):
        LoadScenario(ok)
    assert LoadScenario(ok, name="Mine").gains.K_Pr == 800.0


def test_default_file_exists():
    assert DEFAULT_SCENARIO_FILE.is_file()


def test_the_seed_is_one_field_for_the_whole_run():
    assert LoadScenario(overrides=["seed=123"]).seed == 123
    with pytest.raises(ScenarioError, match="ft_sensor.seed"):  # moved to the top level
        LoadScenario(overrides=["ft_sensor.seed=3"])
    assert LoadScenario(overrides=["driver.dynamics=gravity_coriolis"]).driver.dynamics == \
        "gravity_coriolis"
