"""grinding.model.reach: the nominal path checked end to end before a run, and the wrist's
hold of the force."""

import pytest

from conftest import ElbowMarginBetweenEnds
from grinding.config import LoadScenario, ScenarioError
from grinding.model.reach import CheckPathReachable, CheckWristHoldsTheForce


def test_a_path_that_crosses_the_margin_between_waypoints_is_refused():
    # A stroke up a low, near wall folds the elbow (joint 4) most in its
    # middle, not at its ends: checking the waypoints alone would pass it.
    # (The start pose 1 cm off the wall: the approach bends the elbow less.)
    path = ["wall.distance_m=0.75", "wall.height_m=0.35",
            "task.waypoints_m=[[0.0, -0.2], [0.0, 0.2]]", "task.start_distance_m=0.01"]
    margin = ElbowMarginBetweenEnds(path)
    CheckPathReachable(LoadScenario(overrides=path))  # with the default margin, it passes
    # A supervisor margin that the ends respect and the middle does not.
    s = LoadScenario(overrides=[*path, f"safety.joint_limit_margin_deg={margin}"])
    with pytest.raises(ScenarioError, match=r"'task.waypoints_m'.*between waypoints 0 and 1"
                                            r".*joint 4"):
        CheckPathReachable(s)


def test_a_force_the_joints_cannot_hold_is_refused_naming_the_force():
    with pytest.raises(ScenarioError, match="'task.force_N'.*joint"):
        CheckPathReachable(LoadScenario(overrides=["task.force_N=3000"]))


@pytest.mark.parametrize("force, needed", [(80, 15), (120, 24)])
def test_a_force_the_wrist_cannot_hold_on_a_soft_wall_is_refused(force, needed):
    """On a wall of 1e5 Pa the paper's wrist (k_i = 10 N.m/rad) lets the disc roll over.

    The stiffness the refusal names is one measured to hold it
    (CheckWristHoldsTheForce's docstring: at 80 N the one below it was
    measured to let it roll); on the paper's wall k_i = 10 holds either force.
    """
    CheckWristHoldsTheForce(LoadScenario(overrides=[f"task.force_N={force}"]))
    soft = ["wall.hydroelastic_modulus_Pa=1e5", f"task.force_N={force}"]
    with pytest.raises(ScenarioError, match=rf"gains.k_i_Nm_per_rad.*at least {needed} N.m/rad"):
        CheckWristHoldsTheForce(LoadScenario(overrides=soft))
    with pytest.raises(ScenarioError, match="gains.k_i_Nm_per_rad"):
        CheckWristHoldsTheForce(LoadScenario(overrides=[
            *soft, f"gains.k_i_Nm_per_rad={needed - 1}"]))
    CheckWristHoldsTheForce(LoadScenario(overrides=[*soft, f"gains.k_i_Nm_per_rad={needed}"]))


def test_a_path_through_the_wrists_singularity_is_named_as_such_not_out_of_reach():
    s = LoadScenario(overrides=["wall.pitch_deg=-5"])
    with pytest.raises(ScenarioError, match=r"'task.waypoints_m': between waypoints 2 and 3, "
                       r".*the wrist's singularity, not out of reach") as info:
        CheckPathReachable(s, suggest=False)
    assert "joint 6 comes to 1.1 deg" in str(info.value)
    CheckPathReachable(LoadScenario(overrides=["wall.pitch_deg=-3"]))  # away from it: passes


def test_a_path_too_fast_for_a_joint_is_refused_naming_the_joint_and_the_speed():
    with pytest.raises(ScenarioError, match=r"'task.waypoints_m': between waypoints 0 and 1.*"
                       r"joint 1 turns at \d+ deg/s at 3.0 m/s"):
        CheckPathReachable(LoadScenario(overrides=["task.v_max_m_per_s=3"]))
