"""The whole hardware chain on the Short scenario, against the direct simulation.

controller -> LCM (memq) -> bridge -> FRI UDP on 127.0.0.1 -> simulated KRC.
"""

import json
import math
import os

import lcm
import numpy as np
import pytest
from drake import lcmt_iiwa_command, lcmt_iiwa_status

from conftest import quiet_scenario
from grinding.apps.replay import main as replay_main
from grinding.apps.sim import main as sim_main
from grinding.config import LoadScenario
from grinding.evaluation.hardware_runs import CompareMetrics, RunHardwareLoopback
from grinding.evaluation.run import RunScenario


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    s = quiet_scenario(name="Short")
    direct, _ = RunScenario(s, out_dir=None, replay=False, figures=False, progress=False)
    out = tmp_path_factory.mktemp("loopback")
    loopback, log = RunHardwareLoopback(s, out, replay=False, figures=False, progress=False)
    return s, direct, loopback, log, out


@pytest.mark.slow
def test_loopback_matches_the_direct_simulation(runs):
    _, direct, loopback, _, _ = runs
    assert loopback["completed"] and loopback["failure"] is None
    table = CompareMetrics(direct, loopback)
    bad = {k: v for k, v in table.items() if not v[2]}
    assert not bad, bad  # within 10 %, force errors within 1 N
    # The comparison is not vacuous: the run pressed and ground.
    assert loopback["grinding_samples"] > 500 and loopback["contact_force_max_N"] > 40


@pytest.mark.slow
def test_the_chain_ran_clean(runs):
    _, _, m, _, _ = runs
    assert m["controller_tick_max_s"] >= m["controller_tick_p99_s"] >= \
        m["controller_tick_p50_s"] > 0
    # The tick's CPU time: positive, and never above its wall time (1 % bins).
    assert 0 < m["controller_tick_cpu_p50_s"] <= 1.02 * m["controller_tick_p50_s"]
    assert m["controller_tick_cpu_max_s"] <= 1.02 * m["controller_tick_max_s"]
    assert m["bridge_holds"] == 0 and m["bridge_final_state"] == "ARMED"
    assert m["krc_misses"] == 0 and m["bridge_lost_packets"] == 0
    assert m["bridge_replies"] == m["krc_cycles"] > 4000
    assert m["bridge_arms"] == 1 and m["bridge_strangers"] == 0
    assert m["controller_foreign_commands"] == 0  # its own commands, heard back, are its own
    assert m["bridge_statistics"]["quality"]["PERFECT"] == m["krc_cycles"]
    for key in ("controller_tick", "bridge_reply_latency", "krc_round_trip"):
        assert 0 < m[f"{key}_p50_s"] <= m[f"{key}_p99_s"] <= m[f"{key}_max_s"], key


@pytest.mark.slow
def test_every_message_is_in_an_lcm_log(runs):
    s, _, m, _, out = runs
    h = s.hardware
    counts, utimes = {}, []
    for event in lcm.EventLog(str(out / "lcm.log"), "r"):
        counts[event.channel] = counts.get(event.channel, 0) + 1
        if event.channel == h.status_channel:
            utimes.append(lcmt_iiwa_status.decode(event.data).utime)
        elif event.channel == h.command_channel:
            lcmt_iiwa_command.decode(event.data)
    assert counts[h.status_channel] == counts[h.ft_channel] == m["krc_cycles"]
    # One command per control tick, until the controller's end.
    assert abs(counts[h.command_channel] - m["krc_cycles"]) <= 1
    assert sum(counts.values()) == m["lcm_messages_logged"]
    assert counts == m["lcm_messages_published"]  # every message published is in the log
    assert not (out / ".signals").exists()  # the spooled signals are in log.npz now
    assert utimes == [2000 * k for k in range(len(utimes))]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] and (out / "log.npz").is_file()
    assert (out / "scenario.yaml").is_file()


@pytest.mark.slow
def test_replay_reproduces_the_commands_and_the_figures(runs, tmp_path):
    _, _, loopback, _, out = runs
    replay_out = tmp_path / "replay"
    assert replay_main([str(out / "lcm.log"), "--out", str(replay_out)]) == 0
    m = json.loads((replay_out / "metrics.json").read_text())
    assert m["replay_commands_match"] and m["replay_command_max_diff"] == 0.0
    assert m["replay_commands_compared"] > 4000
    # The controller's own signals are the run's; the figures are regenerated.
    assert m["force_error_max_N"] == pytest.approx(loopback["force_error_max_N"], abs=1e-9)
    assert m["ground_truth"] is False
    assert len(list(replay_out.glob("fig*.png"))) == 10  # Figs. 3-12


@pytest.mark.slow
def test_replay_estimates_the_removal_map_of_the_run(runs, tmp_path):
    # No pressure field on hardware: the map from the measured force, the F/T
    # wrench's centre of pressure and the commanded path, against the
    # simulated cell's own (the loopback's KRC).
    _, _, loopback, _, out = runs
    replay_out = tmp_path / "replay"
    assert replay_main([str(out / "lcm.log"), "--out", str(replay_out), "--no-figures"]) == 0
    m = json.loads((replay_out / "metrics.json").read_text())
    assert m["removal_estimated"] is True and loopback["removal_estimated"] is False
    truth, estimate = np.load(out / "log.npz"), np.load(replay_out / "log.npz")
    region = truth["removal_region"]
    assert np.array_equal(region, estimate["removal_region"])
    a, b = truth["removal_depth_m"][region], estimate["removal_depth_m"][region]
    assert np.corrcoef(a, b)[0, 1] > 0.9
    for key in ("removed_volume_mm3", "grinding_energy_J", "removal_depth_mean_um"):
        assert m[key] == pytest.approx(loopback[key], rel=0.1), key
    # The estimate keeps its own energy balance.
    e_c = runs[0].wall.specific_grinding_energy_J_per_mm3
    assert m["removed_volume_mm3"] * e_c == pytest.approx(m["grinding_energy_J"], rel=0.01)


@pytest.mark.slow
def test_replay_through_another_controller_says_the_commands_differ(runs, tmp_path):
    out = runs[4]
    replay_out = tmp_path / "replay"
    code = replay_main([str(out / "lcm.log"), "--out", str(replay_out), "--no-figures",
                        "--controller", "impedance"])
    assert code == 1
    m = json.loads((replay_out / "metrics.json").read_text())
    assert m["controller"] == "impedance" and not m["replay_commands_match"]
    assert m["replay_command_max_diff"] > 1e-3




@pytest.mark.slow
def test_cli_hardware_loopback_writes_the_same_files(tmp_path):
    out = tmp_path / "run"
    code = sim_main(["--scenario-name", "Short", "--out", str(out), "--quiet",
                     "--duration", "0.3", "--hardware-loopback"])
    assert code == 1  # 0.3 s cannot finish the path
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["hardware_loopback"] and metrics["sim_time_s"] == pytest.approx(0.3)
    assert math.isfinite(metrics["controller_tick_p99_s"])
    assert len(list(out.glob("fig*.png"))) == 10  # Figs. 3-12
    for name in ("log.npz", "lcm.log", "scenario.yaml", "replay.html"):
        assert (out / name).is_file(), name
    # The run's own scenario and controller, for grinding-replay and --scenario.
    assert metrics["controller"] == "smooth" and metrics["scenario_name"] == "Short"
    assert LoadScenario(out / "scenario.yaml", name="Short").task.force_N == 80.0
    assert set(np.load(out / "log.npz").files) >= {"t", "F_d", "F_filtered", "zmp_T"}


def test_cli_hardware_loopback_bad_timing_exits_2(capsys):
    code = sim_main(["--scenario-name", "Short", "--quiet", "--hardware-loopback",
                     "--set", "control.rate_hz=1000", "--set", "plant.time_step=0.001"])
    assert code == 2
    assert "hardware.fri_cycle_s" in capsys.readouterr().err


def test_a_controller_whose_impedance_the_bridge_does_not_send_fails_safe(tmp_path):
    # The admittance baseline holds joints 1, 2, 4 stiff; the bridge sends zero there.
    s = quiet_scenario(name="Short")
    m, _ = RunHardwareLoopback(s, tmp_path, replay=False, figures=False, progress=False,
                               duration_s=0.05, controller="admittance")
    assert not m["completed"]
    assert m["failure"].startswith("ImpedanceMismatchError") and "joint_stiffness" in m["failure"]
    assert m["bridge_final_state"] == "WAITING"  # never armed: the arm was held
    assert json.loads((tmp_path / "metrics.json").read_text())["failure"] == m["failure"]


# ---------------------------------------------------------------------------
# The review's attacks on the whole chain, and the free-running KRC.


@pytest.mark.slow
def test_a_stranger_answering_with_utime_plus_one_holds_the_arm_and_stops_the_controller(
        tmp_path):
    from grinding.hardware.lcm_messages import MakeCommand

    s = quiet_scenario(name="Short")
    sent = {}

    def stranger(chain, k):
        if k == 200:  # armed by then: a publisher that uses the last status's utime + 1
            utime = 2000 * k + 1
            sent["q"] = np.full(7, 0.3)
            chain.lcm.Publish(s.hardware.command_channel,
                              MakeCommand(utime, sent["q"], np.full(7, 30.0)).encode())

    m, _ = RunHardwareLoopback(s, tmp_path, replay=False, figures=False, progress=False,
                               duration_s=0.6, on_cycle=stranger)
    assert m["bridge_final_state"] == "HOLD"
    assert "names no status published" in m["failure"] or "another controller" in m["failure"]
    stats = m["bridge_statistics"]
    assert stats["unanswered_commands"] == 1 and stats["holds"] == 1
    assert m["controller_foreign_commands"] == 1
    # The controller asked for the hold too, at once (not merely falling silent).
    assert stats["hold_requests"] == 1
    # The arm never got the stranger's setpoint: every commanded position logged is
    # the controller's or the hold's (the KRC's commanded q stays near the start pose).
    log = np.load(tmp_path / "log.npz")
    assert np.max(np.abs(log["q_cmd"] - sent["q"])) > 0.2


@pytest.mark.slow
def test_single_lost_packets_at_1_percent_random_loss_do_not_stop_the_grinding():
    from grinding.hardware.simulated_krc import LinkImpairment

    s = quiet_scenario(name="Short")
    link = LinkImpairment(loss=0.01, seed=1)
    m, _ = RunHardwareLoopback(s, None, replay=False, figures=False, progress=False,
                               inject=link)
    assert link.dropped > 0.005 * m["krc_cycles"]  # about 1 % of the cycles (48 here)
    assert m["completed"] and m["failure"] is None
    assert m["bridge_holds"] == 0 and m["krc_misses"] == link.dropped
    assert m["grinding_samples"] > 500 and m["bridge_statistics"]["lost"] == link.dropped


@pytest.mark.slow
def test_the_free_running_chain_runs_in_three_processes(tmp_path):
    """Counts and files, not times: the figures are the benchmarks' (timing on a
    shared machine is theirs to report)."""
    from grinding.evaluation.hardware_runs import RunFreeRunningLoopback

    s = quiet_scenario(name="Short")
    before, policy = os.sched_getaffinity(0), os.sched_getscheduler(0)
    m, log = RunFreeRunningLoopback(s, tmp_path, figures=False, progress=False,
                                    duration_s=0.5)
    assert m["free_running"] and m["krc_cycles"] >= 250  # 0.5 s of 2 ms cycles, and more
    stats = m["bridge_statistics"]
    # Every packet the link did not drop reaches the bridge; the last measurement may reach
    # it before the KRC, stopping, closes that cycle and counts it.
    delivered = m["krc_cycles"] - m["krc_link_dropped"] - stats["lost"]
    assert delivered <= stats["packets"] <= delivered + 1
    assert stats["replies"] <= stats["packets"]
    assert m["controller_statuses"] > 0 and m["controller_commands"] > 0
    assert sum(m["krc_quality"].values()) == m["krc_cycles"]
    assert 0 <= m["bridge_stale_fraction"] <= 1 and 0 <= m["krc_miss_fraction"] <= 1
    placement = m["placement"]
    assert placement["bridge"]["priority"] in ("fifo", "nice -10", "none")
    assert placement["controller"]["priority"] in ("fifo", "nice -10", "none")
    if len(os.sched_getaffinity(0)) >= 2 and placement["controller"]["cpus"] != "any":
        # The controller alone on its CPU, the children on the others.
        assert placement["controller"]["cpus"] not in placement["krc"]["cpus"].split(",")
        assert placement["bridge"]["cpus"] == placement["krc"]["cpus"]
    # The placement ends with the run: this process runs where it did before.
    assert os.sched_getaffinity(0) == before and os.sched_getscheduler(0) == policy
    for name in ("metrics.json", "log.npz", "lcm.log", "scenario.yaml"):
        assert (tmp_path / name).is_file(), name
    assert not (tmp_path / ".signals").exists()
    assert log["t"].size > 0 and log["t"][0] >= 0.0
