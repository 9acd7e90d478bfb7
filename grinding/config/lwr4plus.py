"""The KUKA LWR 4+'s own figures: what no scenario may exceed.

From ``shared/reference/lwr4plus.md`` (the limits of CentroEPiaggio/kuka-lwr's
model; KUKA's joint names A1, A2, E1, A3, A4, A5, A6 are our joints 1-7).
The arm model (``models/lwr4plus.urdf``) carries the same figures; a test
keeps the two equal. The loader bounds every limit of the hardware path by
these (``grinding.config.validation``).
"""

from __future__ import annotations

JOINT_NAMES = ("A1", "A2", "E1", "A3", "A4", "A5", "A6")
# Position limits, +- [deg].
POSITION_LIMITS_DEG = (170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0)
# Velocity limits [deg/s].
VELOCITY_LIMITS_DEG_PER_S = (110.0, 110.0, 128.0, 128.0, 204.0, 184.0, 184.0)
# Torque limits [N.m].
TORQUE_LIMITS_NM = (176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0)
# The FRI cycle the KRC accepts [s] (FRI 1.x: 1-100 ms).
FRI_CYCLE_RANGE_S = (0.001, 0.1)
