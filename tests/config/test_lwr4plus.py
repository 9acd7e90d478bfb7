"""grinding.config.lwr4plus: the KUKA LWR 4+'s figures."""

import numpy as np

from grinding.config import LoadScenario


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
