"""grinding.config.validation: values checked at load time, each error one line naming its field."""

import re

import pytest

from grinding.config import LoadScenario, ScenarioError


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


@pytest.mark.parametrize("text, interface, problem", [
    ("192.168.0.20", False, None), (" 10.0.0.1 ", True, None), ("0.0.0.0", True, None),
    ("0.0.0.0", False, "must name one host"), ("239.255.76.67", True, "local interface"),
    ("239.255.76.67", False, "must name one host"), ("255.255.255.255", False, "one host"),
    ("192.168.0", False, "must be an IPv4 address"), ("krc.local", True, "IPv4 address")])
def test_ipv4_problem_tells_a_host_from_an_interface(text, interface, problem):
    from grinding.config.validation import Ipv4Problem

    found = Ipv4Problem(text, interface)
    assert found is None if problem is None else problem in found


@pytest.mark.parametrize("url, allow, problem", [
    ("memq://", False, None), ("udpm://239.255.76.67:7667?ttl=0", False, None),
    ("udpm://239.255.76.67:7667", False, None),  # LCM's default TTL, 0
    ("udpm://239.255.76.67:7667?ttl=1", False, "multicast TTL 1"),
    ("udpm://239.255.76.67:7667?ttl=1", True, None),
    ("udpm://239.255.76.67:7667?ttl=256", True, "0..255"),
    ("udpm://239.255.76.67:7667?ttl=x", True, "must be an integer"),
    ("udpm://192.168.0.1:7667", True, "IPv4 multicast group"),
    ("udpm://239.255.76.67", True, "IPv4 multicast group"),  # no port
    ("tcpq://host:7700", False, "may reach beyond"), ("tcpq://host:7700", True, None),
    ("239.255.76.67:7667", True, "must be an LCM URL")])
def test_lcm_url_problem_keeps_the_bus_on_this_machine_unless_allowed(url, allow, problem):
    from grinding.config.validation import LcmUrlProblem

    found = LcmUrlProblem(url, allow)
    assert found is None if problem is None else problem in found
