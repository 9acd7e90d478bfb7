"""Closed-loop runs of the controller on the simulated cell (the main job's core).

The bounds are the controller issue's targets, met by the same gains on the
paper's scenario, on a wall tilted by 5 degrees and on a wall 5 cm nearer,
each over its whole path, with the sensors' noise and the grinding process's
tangential force on. An ablation shows each bound can fail.
"""

import json
import math

import numpy as np
import pytest

from grinding.apps.sim import main
from grinding.config import LoadScenario
from grinding.evaluation.run import RunScenario
from grinding.model.reach import CheckWristHoldsTheForce

SCENARIOS = ("Paper", "TiltedWall", "NearWall")
_RUNS: dict = {}


def _run(name: str, *overrides: str, duration_s=None):
    key = (name, overrides, duration_s)
    if key not in _RUNS:
        s = LoadScenario(name=name, overrides=["camera.enabled=false", *overrides])
        _RUNS[key] = (s, *RunScenario(s, out_dir=None, replay=False, figures=False,
                                      progress=False, duration_s=duration_s))
    return _RUNS[key]


@pytest.fixture(scope="module", params=SCENARIOS)
def run(request):
    return _run(request.param)


@pytest.mark.slow
def test_free_space_tracking(run):
    _, m, log = run
    assert m["free_space_error_max_mm"] <= 5.0
    # The approach really moved: the disc travelled toward the wall.
    assert np.linalg.norm(log["p"][-1] - log["p"][0]) > 0.05


@pytest.mark.slow
def test_smooth_contact_without_impact(run):
    s, m, log = run
    assert math.isfinite(m["first_contact_time_s"])
    assert math.isfinite(m["impact_time_s"])
    assert m["impact_overshoot_N"] <= 2.0
    assert m["contact_force_max_N"] <= 1.05 * s.task.force_N
    # S_f rose continuously from its value at the start (small: the disc
    # starts at or beyond half the transition range) to 1, in small steps.
    assert log["S_f"][0] < 0.1 and log["S_f"][-1] == 1.0
    assert np.max(np.abs(np.diff(log["S_f"]))) < 0.1


@pytest.mark.slow
def test_force_holding(run):
    s, m, log = run
    assert m["completed"]
    assert not m["contact_lost_in_grinding"]
    assert m["grinding_samples"] > 5000
    assert m["force_error_max_N"] <= 5.0
    assert m["force_error_rms_N"] <= 2.0
    # The grinding's drag was on throughout: its reaction torque about the
    # spindle is about c N (2/3 R) for an even pressure.
    grinding = log["t"] > m["impact_time_s"] + s.task.ramp_time_s + 0.5
    torque = np.linalg.norm(log["process_torque_W"][grinding], axis=1)
    even = s.tool.tangential_force_coefficient * s.task.force_N * s.tool.disc_diameter_m / 3
    assert np.min(torque) > 0.7 * even


@pytest.mark.slow
def test_path_following(run):
    _, m, _ = run
    assert m["path_error_max_mm"] <= 5.0
    assert m["zmp_inside_fraction"] >= 0.95


@pytest.mark.slow
def test_eq7_as_printed_overshoots_at_impact():
    """Ablation: Eq. 7 against the unfiltered reference breaks the impact bound."""
    _, m, _ = _run("Short", "gains.force_feedback=eq7", duration_s=8.0)
    assert m["impact_overshoot_N"] > 2.0


@pytest.mark.slow
def test_pressing_comes_from_the_force_reference():
    """The same run with a 5 N target never presses hard: the test can fail."""
    # (The approach schedule's touch force, D_f v_c, must stay below the target: a
    # 1 mm/s creep touches with 3 N.)
    _, m, _ = _run("Short", "task.force_N=5.0", "transition.contact_speed_m_per_s=0.001",
                   duration_s=8.5)
    assert math.isfinite(m["first_contact_time_s"])
    assert m["contact_force_max_N"] < 8.0


@pytest.mark.slow
def test_main_job_writes_its_outputs(tmp_path):
    out = tmp_path / "run"
    code = main(["--scenario-name", "Short", "--out", str(out), "--quiet",
                 "--set", "ft_sensor.force_noise_std_N=0.5", "--duration", "3.0"])
    assert code == 1  # 3 s cannot finish the path
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("first_contact_time_s", "impact_time_s", "impact_overshoot_N",
                "contact_force_max_N", "force_error_rms_N", "force_error_max_N",
                "path_error_rms_mm", "path_error_max_mm", "free_space_error_max_mm",
                "wrist_torque_max_Nm", "zmp_inside_fraction", "sim_time_s", "wall_time_s",
                "realtime_factor", "completed"):
        assert key in metrics
    assert metrics["completed"] is False
    names = [f"fig{n:02d}_" for n in range(3, 13)]  # Figs. 3-11 and the removal map
    files = sorted(p.name for p in out.glob("fig*.png"))
    assert [f[:6] for f in files] == names
    assert (out / "replay.html").stat().st_size > 10_000
    assert set(np.load(out / "log.npz").files) >= {"t", "F_d", "F_filtered", "zmp_T"}


def test_bad_input_exits_2_with_one_line(capsys):
    assert main(["--set", "gains.K_Pr=-5", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "gains.K_Pr" in err[0]
    assert main(["--set", "gains.KPr=5", "--quiet"]) == 2
    assert main(["--scenario", "/nonexistent.yaml", "--quiet"]) == 2


def _Bounds(s, m):
    """The closed-loop bounds the default controller is held to."""
    assert m["completed"], (m["failure"], m["safety_stop"])
    assert m["impact_overshoot_N"] <= 2.0
    assert m["touchdown_peak_N"] <= 1.05 * s.task.force_N
    assert m["contact_force_max_N"] <= 1.05 * s.task.force_N
    assert m["force_error_rms_N"] <= 2.0 and m["force_error_max_N"] <= 5.0
    assert m["force_error_true_max_N"] <= 5.0
    assert m["path_error_max_mm"] <= 5.0


@pytest.mark.parametrize("overrides", [
    ("wall.yaw_deg=6", "wall.pitch_deg=-6"),  # a compound tilt, the start pose solved
    # A wall 10x softer, with the wrist stiffness its refusal names for k_i = 10
    # (CheckWristHoldsTheForce; tests/model/test_kinematics.py).
    ("wall.hydroelastic_modulus_Pa=1e5", "gains.k_i_Nm_per_rad=15"),
])
@pytest.mark.slow
def test_the_default_meets_its_bounds_on_other_walls(overrides):
    s, m, _ = _run("Short", *overrides)
    assert s.robot.initial_q_deg is None
    CheckWristHoldsTheForce(s)  # grinding-sim would run it
    _Bounds(s, m)


@pytest.mark.slow
def test_the_paper_as_printed_runs_to_its_end_and_writes_its_outputs(tmp_path, capsys):
    # Numbers reported, not bounded: the paper's law may miss the default's bounds.
    out = tmp_path / "printed"
    code = main(["--scenario-name", "PaperAsPrinted", "--out", str(out), "--quiet",
                 "--no-replay", "--set", "task.waypoints_m=[[-0.06, 0.0], [-0.03, 0.0]]"])
    metrics = json.loads((out / "metrics.json").read_text())
    assert code == (0 if metrics["completed"] else 1)
    assert metrics["sim_time_s"] >= metrics["grinding_end_s"]
    assert (out / "log.npz").is_file() and len(list(out.glob("fig*.png"))) == 10
    with capsys.disabled():
        print("\nPaperAsPrinted on Short's path: " + ", ".join(
            f"{k} {metrics[k]:.2f}" for k in (
                "touchdown_peak_N", "force_error_ramp_max_N", "force_error_true_max_N",
                "path_error_max_mm", "cop_median_offset_mm") if metrics.get(k) is not None))


@pytest.mark.slow
def test_the_compliant_wrist_turns_the_disc_onto_a_wall_it_was_not_told_of():
    # UnknownTilt: the real wall pitched 3 deg, the controller told it is flat.
    # The default's compliant wrist lets the contact turn the disc flat on the
    # real wall; a stiff wrist holds it at the told angle, and the pressure
    # gathers toward one side of the disc.
    s, m, _ = _run("UnknownTilt", "task.waypoints_m=[[-0.06, 0.0], [-0.03, 0.0]]")
    assert m["completed"] and m["force_error_max_N"] <= 5.0
    _, stiff, _ = _run("UnknownTilt", "task.waypoints_m=[[-0.06, 0.0], [-0.03, 0.0]]",
                       "gains.k_i_Nm_per_rad=200")
    assert stiff["cop_median_offset_mm"] > 25.0
    assert stiff["cop_median_offset_mm"] > 1.5 * m["cop_median_offset_mm"]


def test_one_advance_with_its_progress_from_the_monitor(capsys):
    s = LoadScenario(name="Short", overrides=["camera.enabled=false"])
    m, _ = RunScenario(s, out_dir=None, replay=False, figures=False, progress=True,
                       duration_s=0.6)
    err = capsys.readouterr().err
    assert "\r" not in err  # stderr is no terminal here: a line, not a bar
    assert err.startswith("ended at 0.60/0.60 s sim in the approach (its end), ")
    assert err.endswith("x real time\n") and err.count("\n") == 1
    assert m["sim_time_s"] == pytest.approx(0.6)


@pytest.mark.slow
def test_a_driver_that_cancels_coriolis_meets_the_bounds():
    """driver.dynamics: gravity_coriolis: the KRC cancels c, mu leaves it out."""
    s, m, _ = _run("Short", "driver.dynamics=gravity_coriolis")
    _Bounds(s, m)
