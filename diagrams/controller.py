"""The controller diagram by name: the paper's smooth transition or a baseline.

``MakeController(scenario, controller="smooth")`` is what a user calls; every
controller exports the same ports (``grinding.diagrams.smooth_controller``'s
module docstring lists them), so a station cannot tell them apart. It
builds the controller's one arm model (``grinding.model.arm_model.ArmModel``)
and passes it to every block that needs the arm's kinematics or dynamics.
"""

from __future__ import annotations

from collections.abc import Callable

from pydrake.systems.framework import Diagram, System

from grinding.config import Scenario, ScenarioError
from grinding.control.baselines import CONTROLLER_NAMES
from grinding.control.trajectory import PathTrajectory
from grinding.diagrams.baselines import (
    MakeAdmittanceController,
    MakeHardSwitchController,
    MakeImpedanceController,
)
from grinding.diagrams.smooth_controller import DISTANCE_SOURCES, MakeSmoothController
from grinding.model.arm_model import ArmModel

CONTROLLERS: dict[str, Callable[..., Diagram]] = {
    "smooth": MakeSmoothController,
    "hard-switch": MakeHardSwitchController,
    "impedance": MakeImpedanceController,
    "admittance": MakeAdmittanceController,
}
assert tuple(CONTROLLERS) == CONTROLLER_NAMES


def MakeController(scenario: Scenario, *, controller: str = "smooth",
                   path: PathTrajectory | None = None,
                   distance: str = "geometric", model: ArmModel | None = None,
                   force_law: Callable[[Scenario], System] | None = None,
                   runtime_inputs: bool = False) -> Diagram:
    """The controller diagram called ``controller`` (one of CONTROLLER_NAMES).

    Connect it to a station (``grinding.MakeStation``) port by port, or let
    ``grinding.BuildClosedLoop`` do it; before simulating, call
    ``grinding.diagrams.station.InitializeContext`` once on the simulator's
    root context (it seeds every noise source, the controller's too). Its
    outputs ``F_normal`` (the F/T sensor's normal force on the wall, raw) and
    ``F_filtered`` (its moving average, Eq. 7) are the controller's view of
    the contact force.

    Args:
        scenario: A validated scenario (``grinding.LoadScenario``).
        controller: "smooth" (the paper's, Figure 2) or a baseline:
            "hard-switch", "impedance", "admittance".
        path: The wrist centre's path (default ``MakePath(scenario)``).
        distance: The source of D_wall, "geometric" or "camera" (the smooth
            controller only; the controller then takes ``camera_rgb``).
        model: The controller's arm model (default: one built here, once).
        force_law: The smooth controller only: makes the block in the force
            loop's place from the scenario, with ForceLoop's ports
            (``MakeSmoothController``); None: the paper's ForceLoop.
        runtime_inputs: The smooth controller only: export the optional
            inputs ``F_final`` [N] and ``speed_scale`` [-] (unconnected:
            the scenario's force and the planned path's speed).

    After building: the controller's only random source is the geometric
    distance's noise; one ``SetRandomContext`` of the root diagram seeds it
    (``grinding.diagrams.station.InitializeContext``).

    Raises:
        ScenarioError: An unknown controller or distance, or the camera, a
            force law or the runtime inputs with a baseline (the message
            names the value).
    """
    if controller not in CONTROLLERS:
        raise ScenarioError(f"unknown controller '{controller}' "
                            f"(known: {', '.join(CONTROLLER_NAMES)})")
    if distance not in DISTANCE_SOURCES:
        raise ScenarioError(f"distance must be one of {DISTANCE_SOURCES}, got '{distance}'")
    if controller != "smooth" and distance != "geometric":
        raise ScenarioError(f"the camera distance drives the smooth controller only, "
                            f"not '{controller}'")
    if controller != "smooth" and (force_law is not None or runtime_inputs):
        raise ScenarioError(f"force_law and runtime_inputs are the smooth controller's, "
                            f"not '{controller}'s")
    model = ArmModel(scenario) if model is None else model
    if controller == "smooth":
        return MakeSmoothController(scenario, path, distance=distance, model=model,
                                    force_law=force_law, runtime_inputs=runtime_inputs)
    return CONTROLLERS[controller](scenario, path, model=model)
