"""Scenario loading: strict keys, typed values, validation, named scenarios."""

import re
import textwrap

import numpy as np
import pytest

from grinding.config import DEFAULT_SCENARIO_FILE, LoadScenario, Scenario, ScenarioError
from grinding.model.reach import CheckPathReachable

NAMES = ["Paper", "TiltedWall", "NearWall", "Short", "PaperAsPrinted", "UnknownTilt"]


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
    ("transition.distance_filter_time_s=-0.1", "transition.distance_filter_time_s"),
    ("transition.contact_speed_m_per_s=0", "transition.contact_speed_m_per_s"),
    ("transition.approach_deceleration_m_per_s2=-1", "transition.approach_deceleration_m_per_s2"),
    ("transition.creep_distance_m=0.0001", "transition.creep_distance_m"),
    # The touch force D_f v_c (3000 x 0.03 = 90 N) above the target force.
    ("transition.contact_speed_m_per_s=0.03", "transition.contact_speed_m_per_s"),
    # ... or below the contact threshold (0.3 N: never felt).
    ("transition.contact_speed_m_per_s=0.0001", "transition.contact_speed_m_per_s"),
    ("gains.force_ramp_start=impact", "gains.force_ramp_start"),
    # The approach schedule's creep needs the ramp from the contact and the damping.
    ("gains.force_ramp_start=latch", "gains.force_ramp_start"),
    ("gains.approach_damping=false", "gains.approach_damping"),
    ("gains.force_damping_Ns_per_m=0", "gains.force_damping_Ns_per_m"),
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


def test_the_contact_threshold_follows_the_sensor_unless_given():
    from grinding.config import ContactThreshold, FilteredSensorNoise

    paper = LoadScenario()
    assert paper.transition.contact_force_N is None
    assert ContactThreshold(paper) == pytest.approx(1.5, abs=0.1)
    # Raising the noise alone keeps the scenario valid: the threshold follows.
    noisy = LoadScenario(overrides=["ft_sensor.force_noise_std_N=6.0"])
    white, _ = FilteredSensorNoise(noisy)
    assert white == pytest.approx(6.0 / np.sqrt(200))
    assert ContactThreshold(noisy) > 3 * ContactThreshold(paper) - 0.5
    # An explicit value is kept, and still checked against the noise.
    assert ContactThreshold(LoadScenario(overrides=["transition.contact_force_N=2.5"])) == 2.5
    with pytest.raises(ScenarioError, match="transition.contact_force_N"):
        LoadScenario(overrides=["ft_sensor.force_noise_std_N=6.0",
                                "transition.contact_force_N=1.5"])


def test_the_filtered_vibration_follows_the_moving_average_gain():
    from grinding.config import FilteredSensorNoise

    s = LoadScenario(overrides=["ft_sensor.force_noise_std_N=0",
                                "ft_sensor.vibration_force_N=[1.0]"])
    n, fs, f = 200, 1000.0, 11000.0 / 60
    t = np.arange(4000) / fs
    signal = np.sin(2 * np.pi * f * t)
    filtered = np.convolve(signal, np.ones(n) / n, mode="valid")
    assert FilteredSensorNoise(s)[1] == pytest.approx(np.abs(filtered).max(), rel=0.02)


def test_the_bridge_listens_on_loopback_and_hears_the_loopback_krc_by_default():
    h = LoadScenario().hardware
    assert h.bridge_host == "127.0.0.1" and h.krc_address == "127.0.0.1"
    h = LoadScenario(overrides=["hardware.bridge_host=192.168.0.100",
                                "hardware.krc_address=192.168.0.20"]).hardware
    assert (h.bridge_host, h.krc_address) == ("192.168.0.100", "192.168.0.20")
    assert LoadScenario(overrides=["hardware.bridge_host=0.0.0.0",
                                   "hardware.krc_address=10.0.0.7"]).hardware.bridge_host


@pytest.mark.parametrize("override, message", [
    ("hardware.bridge_host=bridge.local", "'hardware.bridge_host': must be an IPv4 address"),
    ("hardware.bridge_host=224.0.0.5", "'hardware.bridge_host': must be a local interface"),
    ("hardware.krc_address=0.0.0.0", "'hardware.krc_address': must name one host"),
    ("hardware.krc_address=255.255.255.255", "'hardware.krc_address': must name one host"),
    ("hardware.krc_address=192.168.0.256", "'hardware.krc_address': must be an IPv4"),
    ("hardware.krc_address=192.168.0.20",
     "'hardware.krc_address': 192.168.0.20 cannot reach a bridge listening on 127.0.0.1"),
    ("hardware.max_missed_cycles=501", "'hardware.max_missed_cycles': 501 cycles"),
])
def test_bad_bridge_addresses_name_their_field(override, message):
    with pytest.raises(ScenarioError, match=message.replace(".", r"\.")):
        LoadScenario(overrides=[override])


def test_errors_stay_on_one_line_whatever_the_value_holds():
    for override in ('robot.lock_mode="glued\\nand\\rstuck"', "task.force_N=[unclosed",
                     "task.force_N=2001-02-30"):
        with pytest.raises(ScenarioError) as e:
            LoadScenario(overrides=[override])
        assert len(str(e.value).splitlines()) == 1, str(e.value)
    with pytest.raises(ScenarioError, match=r"end of stream \(line 1, column 2\)") as e:
        LoadScenario(text="'")
    assert len(str(e.value).splitlines()) == 1


def test_repeat_grinds_the_path_back_and_forth():
    from grinding.config import RepeatPath
    from grinding.control.trajectory import MakePath

    s = LoadScenario()
    w = s.task.waypoints_m
    three = RepeatPath(s, 3)
    assert three.task.waypoints_m == w + w[::-1][1:] + w[1:]
    assert s.task.waypoints_m == w  # a copy
    assert RepeatPath(s, 1).task.waypoints_m == w
    # Each pass takes as long as the first one's grinding.
    one, two = MakePath(s), MakePath(RepeatPath(s, 2))
    grinding = one.duration - one.segment_start_times[1]
    assert two.duration - one.duration == pytest.approx(grinding, rel=1e-9)
    with pytest.raises(ScenarioError, match="--repeat must be >= 1"):
        RepeatPath(s, 0)
    with pytest.raises(ScenarioError, match="one waypoint"):
        RepeatPath(LoadScenario(overrides=["task.waypoints_m=[[0.0, 0.0]]"]), 2)


def test_repeat_takes_a_raster_as_the_waypoints_it_expands_into():
    # The main job passes every scenario through RepeatPath, rasters too.
    from grinding.config import PathWaypoints, RepeatPath

    s = LoadScenario(overrides=["task.waypoints_m=null", "task.raster.origin_m=[-0.1, -0.05]",
                                "task.raster.size_m=[0.1, 0.05]",
                                "task.raster.step_over_m=0.025"])
    assert RepeatPath(s, 1) is s
    corners = [list(p) for p in PathWaypoints(s.task)]
    two = RepeatPath(s, 2)
    assert two.task.raster is None and s.task.raster is not None
    assert two.task.waypoints_m == corners + corners[::-1][1:]


def test_the_seed_is_one_field_for_the_whole_run():
    assert LoadScenario(overrides=["seed=123"]).seed == 123
    with pytest.raises(ScenarioError, match="ft_sensor.seed"):  # moved to the top level
        LoadScenario(overrides=["ft_sensor.seed=3"])
    assert LoadScenario(overrides=["driver.dynamics=gravity_coriolis"]).driver.dynamics == \
        "gravity_coriolis"


@pytest.mark.parametrize("override, message", [
    ("hardware.lcm_url=udpm://239.255.76.67:7667?ttl=255",
     "'hardware.lcm_url': multicast TTL 255 puts the bus"),
    ("hardware.lcm_url=udpm://239.255.76.67:7667?ttl=1", "use ttl=0, or set "
     "hardware.allow_network_lcm: true"),
    ("hardware.lcm_url=udpm://239.255.76.67:7667?ttl=many", "TTL must be an integer"),
    ("hardware.lcm_url=udpm://10.0.0.1:7667", "IPv4 multicast group"),
    ("hardware.lcm_url=tcpq://10.0.0.1:7700", "'tcpq://' may reach beyond this machine"),
    ("hardware.lcm_url=localhost", "must be an LCM URL"),
    ("hardware.command_channel=LWR_STATUS",
     "'hardware.status_channel': 'LWR_STATUS' is also hardware.command_channel"),
    ("hardware.camera_channel=LWR_FT", "'hardware.camera_channel': 'LWR_FT' is also "
     "hardware.ft_channel"),
    ("hardware.max_additive_torque_Nm=[1e6,1e6,1e6,1e6,1e6,1e6,1e6]",
     "'hardware.max_additive_torque_Nm[0]': 1e+06 N.m is above the LWR 4+'s torque limit "
     "of joint 1 (A1: 176 N.m)"),
    ("hardware.max_additive_torque_Nm=[176,176,100,100,100,38,38.5]",
     "'hardware.max_additive_torque_Nm[6]'"),
    ("hardware.joint_limit_margin_deg=500",
     "'hardware.joint_limit_margin_deg': 500 deg leaves joint 2 (A2, +-120 deg) no range"),
    ("safety.joint_limit_margin_deg=120", "'safety.joint_limit_margin_deg': 120 deg"),
    ("hardware.allow_network_lcm=2", "hardware.allow_network_lcm"),
])
def test_the_loader_refuses_what_would_endanger_the_arm(override, message):
    with pytest.raises(ScenarioError, match=re.escape(message)):
        LoadScenario(overrides=[override])


def test_a_network_bus_needs_to_be_asked_for_and_the_local_ones_need_not():
    for url in ("memq://", "udpm://239.255.76.67:7667?ttl=0", "udpm://239.255.76.67:7667"):
        assert LoadScenario(overrides=[f"hardware.lcm_url={url}"]).hardware.lcm_url == url
    s = LoadScenario(overrides=["hardware.lcm_url=udpm://239.255.76.67:7667?ttl=1",
                                "hardware.allow_network_lcm=true"])
    assert s.hardware.allow_network_lcm
    # The LWR's own torque limits are allowed, to the figure.
    LoadScenario(overrides=["hardware.max_additive_torque_Nm=[176,176,100,100,100,38,38]"])


def test_the_lwr_figures_are_the_arm_models():
    from grinding.config import lwr4plus
    from grinding.model.cell_model import JointLimits, MakeArmModel

    plant, h = MakeArmModel(LoadScenario(name="Short"), with_tool=False)
    limits = JointLimits(plant, h.arm)
    np.testing.assert_allclose(np.degrees(limits["position_upper"]),
                               lwr4plus.POSITION_LIMITS_DEG)
    np.testing.assert_allclose(np.degrees(-limits["position_lower"]),
                               lwr4plus.POSITION_LIMITS_DEG)
    np.testing.assert_allclose(np.degrees(limits["velocity"]),
                               lwr4plus.VELOCITY_LIMITS_DEG_PER_S)
    np.testing.assert_allclose(limits["effort"], lwr4plus.TORQUE_LIMITS_NM)


def test_the_touch_force_is_the_creep_speed_times_the_damping():
    from grinding.config import CreepSpeed, TouchForce

    s = LoadScenario()
    assert TouchForce(s) == pytest.approx(3000.0 * 0.002)  # D_f v_c
    assert CreepSpeed(s) == pytest.approx(0.002)
    # A larger F_0 asked for wins, and the creep is then faster.
    s = LoadScenario(overrides=["task.initial_force_N=9"])
    assert TouchForce(s) == 9.0 and CreepSpeed(s) == pytest.approx(0.003)
    # Without the schedule, F_0 as given (the paper's 0).
    s = LoadScenario(name="PaperAsPrinted")
    assert TouchForce(s) == 0.0
