"""What the safety supervisor and the FRI bridge share: soft joint limits and the hold.

One source for both ends of the hardware path (``grinding.control.safety``
in the controller, ``grinding.hardware.fri_bridge`` next to the KRC):

- the soft joint limits, the arm model's position limits less a margin
  (the supervisor holds when a measured joint reaches its own
  ``safety.joint_limit_margin_deg``; the bridge clips every setpoint to, and
  holds beyond, ``hardware.joint_limit_margin_deg``);
- the safe hold's joint impedance, ``hardware.hold_stiffness_Nm_per_rad`` and
  ``hardware.hold_damping`` on every joint (KUKA's normalised damping).
"""

from __future__ import annotations

import math

import numpy as np

from grinding.config import Scenario


def SoftJointLimits(limits: dict[str, np.ndarray], margin_deg: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) [rad]: the position limits ``margin_deg`` inside on each side.

    Args:
        limits: The arm model's ``JointLimits`` (``position_lower``,
            ``position_upper`` [rad]).
        margin_deg: The margin [deg].
    """
    margin = math.radians(margin_deg)
    return (np.asarray(limits["position_lower"], float) + margin,
            np.asarray(limits["position_upper"], float) - margin)


def HoldImpedance(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The safe hold's joint stiffness [N.m/rad] and normalised damping [-], joints 1..7."""
    h = scenario.hardware
    return (np.asarray(h.hold_stiffness_Nm_per_rad, float).copy(),
            np.full(7, float(h.hold_damping)))
