"""grinding.control.joint_safety: the soft joint limits and the hold the supervisor and the
bridge share."""

import math

import numpy as np

from grinding.config import LoadScenario
from grinding.control.joint_safety import HoldImpedance, SoftJointLimits


def test_soft_limits_are_the_limits_the_margin_inside_on_each_side():
    limits = {"position_lower": np.radians([-170.0, -120.0]),
              "position_upper": np.radians([170.0, 120.0])}
    lower, upper = SoftJointLimits(limits, 5.0)
    np.testing.assert_allclose(np.degrees(lower), [-165.0, -115.0])
    np.testing.assert_allclose(np.degrees(upper), [165.0, 115.0])
    lower0, _ = SoftJointLimits(limits, 0.0)
    np.testing.assert_array_equal(lower0, limits["position_lower"])
    assert lower is not limits["position_lower"]


def test_the_hold_is_the_hardware_sections_stiffness_and_damping_on_every_joint():
    s = LoadScenario(overrides=["hardware.hold_damping=0.4"])
    k, d = HoldImpedance(s)
    np.testing.assert_array_equal(k, s.hardware.hold_stiffness_Nm_per_rad)
    np.testing.assert_array_equal(d, np.full(7, 0.4))
    k[0] = math.nan  # a copy: the scenario keeps its own
    assert math.isfinite(s.hardware.hold_stiffness_Nm_per_rad[0])
