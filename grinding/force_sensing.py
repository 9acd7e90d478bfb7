"""From the F/T sensor and the arm's pose to the wall's normal force and D_wall."""

import numpy as np
from pydrake.systems.framework import LeafSystem

from grinding.cell_model import ToolMass, WallFacePose
from grinding.scenario import Scenario

G_W = np.array([0.0, 0.0, -9.81])


def NormalForce(wrench_S: np.ndarray, R_WS: np.ndarray, tool_mass_kg: float,
                n_W: np.ndarray) -> float:
    """F_res: the wall's push on the disc along its normal [N], >0 pressing.

    The sensor carries the wall's push and the tool's weight (quasi-static):
    f_S = R_SW (F_wall + m g), so F_wall . n = (R_WS f_S - m g) . n.
    """
    f_W = R_WS @ wrench_S[3:] - tool_mass_kg * G_W
    return float(f_W @ n_W)


def LateralForce(wrench_S: np.ndarray, R_WS: np.ndarray, tool_mass_kg: float,
                 n_W: np.ndarray) -> np.ndarray:
    """The wall's force on the disc in the wall's plane [N], in W.

    F_wall = R_WS f_S - m g (as in :func:`NormalForce`), less its component
    along n: the grinding process's tangential force (and any friction).
    """
    f_W = R_WS @ wrench_S[3:] - tool_mass_kg * G_W
    return f_W - n_W * float(f_W @ n_W)


def DiscWallDistance(p_disc_W: np.ndarray, tool_axis_W: np.ndarray, disc_radius: float,
                     p_WP: np.ndarray, n_W: np.ndarray) -> float:
    """D_wall from geometry: the disc's nearest rim point to the wall plane [m].

    The face centre's height above the wall, less R sin(tilt) when the disc is
    not parallel to the wall (its near rim touches first).
    """
    cos_tilt = min(1.0, abs(float(tool_axis_W @ n_W)))
    return float((p_disc_W - p_WP) @ n_W) - disc_radius * np.sqrt(1.0 - cos_tilt**2)


class NormalForceEstimate(LeafSystem):
    """The measured normal force F_res, the tool's velocity along -n, and the
    measured lateral force (the wall's in-plane force on the disc, in W).

    .. pydrake_system::

        name: NormalForceEstimate
        input_ports:
        - wrench_S
        - R_WS
        - v_disc_W
        output_ports:
        - F_normal
        - v_normal
        - F_lateral_W
    """

    def __init__(self, scenario: Scenario):
        super().__init__()
        self._n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2]
        self._m = ToolMass(scenario.tool)
        self._w = self.DeclareVectorInputPort("wrench_S", 6)
        self._R = self.DeclareVectorInputPort("R_WS", 9)
        self._v = self.DeclareVectorInputPort("v_disc_W", 3)
        force = {self._w.ticket(), self._R.ticket()}
        self.DeclareVectorOutputPort("F_normal", 1, lambda c, o: o.SetAtIndex(0, NormalForce(
            self._w.Eval(c), self._R.Eval(c).reshape(3, 3), self._m, self._n_W)),
            prerequisites_of_calc=force)
        self.DeclareVectorOutputPort("v_normal", 1, lambda c, o: o.SetAtIndex(
            0, -float(self._v.Eval(c) @ self._n_W)), prerequisites_of_calc={self._v.ticket()})
        self.DeclareVectorOutputPort("F_lateral_W", 3, lambda c, o: o.SetFromVector(
            LateralForce(self._w.Eval(c), self._R.Eval(c).reshape(3, 3), self._m,
                         self._n_W)), prerequisites_of_calc=force)


class GeometricWallDistance(LeafSystem):
    """D_wall from the arm's kinematics and the scenario's wall pose, plus noise.

    This stands in for the camera (see the ``D_wall`` port of the controller);
    ``noise`` is a unit white-noise input scaled here by
    ``control.distance_noise_std_m``.

    .. pydrake_system::

        name: GeometricWallDistance
        input_ports:
        - p_disc_W
        - tool_axis_W
        - noise
        output_ports:
        - D_wall
    """

    def __init__(self, scenario: Scenario):
        super().__init__()
        X_WP = WallFacePose(scenario.wall)
        self._p_WP = X_WP.translation().copy()
        self._n_W = X_WP.rotation().matrix()[:, 2]
        self._R = scenario.tool.disc_diameter_m / 2
        self._std = scenario.control.distance_noise_std_m
        self._p = self.DeclareVectorInputPort("p_disc_W", 3)
        self._axis = self.DeclareVectorInputPort("tool_axis_W", 3)
        self._noise = self.DeclareVectorInputPort("noise", 1)
        self.DeclareVectorOutputPort("D_wall", 1, lambda c, o: o.SetAtIndex(0, DiscWallDistance(
            self._p.Eval(c), self._axis.Eval(c), self._R, self._p_WP, self._n_W)
            + self._std * float(self._noise.Eval(c)[0])),
            prerequisites_of_calc={self.all_input_ports_ticket()})
