"""grinding.config.scenario: the named scenarios, their numbers and the values derived from them."""


import numpy as np
import pytest

from grinding.config import LoadScenario, Scenario, ScenarioError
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








def test_unreachable_path_and_impossible_force_are_named():
    far = LoadScenario(overrides=["wall.distance_m=1.5"])
    with pytest.raises(ScenarioError, match="'task.waypoints_m.0.'.*reach"):
        CheckPathReachable(far)
    strong = LoadScenario(overrides=["task.force_N=3000"])
    with pytest.raises(ScenarioError, match="'task.force_N'.*joint"):
        CheckPathReachable(strong)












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










def test_the_seed_is_one_field_for_the_whole_run():
    assert LoadScenario(overrides=["seed=123"]).seed == 123
    with pytest.raises(ScenarioError, match="ft_sensor.seed"):  # moved to the top level
        LoadScenario(overrides=["ft_sensor.seed=3"])
    assert LoadScenario(overrides=["driver.dynamics=gravity_coriolis"]).driver.dynamics == \
        "gravity_coriolis"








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
