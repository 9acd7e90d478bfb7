"""The simulated grinding cell as one Drake diagram with named ports.

The controller diagram talks to the cell only through these ports, which the
hardware interface exports too (so it cannot tell them apart):

Inputs (the KUKA joint-impedance interface, FRI 1.x):
    joint_position_command   q_FRI, 7 [rad]
    joint_torque_command     tau_FRI, additive torques, 7 [N.m]
    joint_stiffness          k_j, 7 [N.m/rad]
    joint_damping            normalised damping zeta_j, 7 [-]

Outputs (what the arm, its sensors and its controller report):
    joint_position_measured  q, 7 [rad]
    joint_velocity_estimated qdot, 7 [rad/s]
    joint_torque_measured    the drives' torques, 7 [N.m]
    joint_torque_external    KUKA-style external torque, 7 [N.m]
    ft_wrench_S              F/T sample [tx ty tz fx fy fz] in S [N.m, N]
    camera_rgb               ImageRgba8U (only if ``camera.enabled``): the
                             tool camera's view as it delivers it (lighting,
                             lens distortion, blur, noise: grinding.cell.camera_sim),
                             rendered when read; its calibration is
                             grinding.perception.camera_calibration.SimulatedCameraCalibration

Simulation-only ground truth, for metrics and figures, never wired to the
controller (the hardware interface has none of them):
    true_contact_force_W, true_contact_centroid_W, true_process_force_W,
    true_process_power_W, true_disc_position_W, true_disc_velocity_W,
    true_tool_axis_W, plant_state,
    and (if ``removal.enabled``) true_removal_depth_m, the depth ground off the
    wall, cell by cell (the subsystem "material_removal",
    grinding.cell.removal.MaterialRemoval, has its grid and DepthMap)
"""

from __future__ import annotations

import numpy as np
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.geometry import (
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Role,
)
from pydrake.math import RigidTransform
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, MatrixGain, RandomSource

from grinding.cell.camera_sim import AddCamera
from grinding.cell.faults import FaultSchedule
from grinding.cell.ft_sensor import ForceTorqueSensor, SpindleVibration
from grinding.cell.kuka_driver import EmulatedKukaDriver
from grinding.cell.process_force import CONTACT_TRUTH_LAYOUT, GrindingProcess
from grinding.cell.removal import MakeMaterialRemoval
from grinding.config import Scenario, ScenarioError
from grinding.diagrams.meshcat_view import AimCamera
from grinding.framework.selectors import AddSelectors
from grinding.model.cell_model import (
    ARM_JOINTS,
    AddArmAndTool,
    AddWall,
    ContactCompliance,
    JointLimits,
    MakeArmModel,
)
from grinding.model.kinematics import StartPose
from grinding.perception.camera_distance import CameraPose_TC


def _CameraPose_BC(scenario: Scenario, X_BT: RigidTransform) -> RigidTransform:
    """The camera's pose in the tool body: d behind the disc face, offset sideways.

    The camera looks along Tz (Drake's camera frame: Cz forward), with Cx = Tx.
    """
    return X_BT @ CameraPose_TC(scenario.camera)


def MakeGrindingStation(scenario: Scenario, meshcat: Meshcat | None = None,
                        faults=()) -> Diagram:
    """Builds the simulated grinding cell.

    Args:
        scenario: A validated scenario.
        meshcat: If given, a MeshcatVisualizer (illustration) and a
            ContactVisualizer (the contact force, an arrow of 400 N per
            metre, seen through the spindle: grinding.model.cell_model's
            SEE_THROUGH_ALPHA) are added, and the camera aimed at the
            disc's first waypoint on the wall
            (grinding.diagrams.meshcat_view.AimCamera).
        faults: grinding.cell.faults.Fault objects; those of the cell (wall bump,
            hole, spindle stall) act on the tool through GrindingProcess's
            ``fault`` input, fed by a FaultSchedule ("fault_schedule").

    Returns:
        The station diagram, named "grinding_station", with the ports listed in
        this module's docstring. Its plant is the subsystem "plant". After
        building the diagram that holds it, call :func:`InitializeContext`
        once, before simulating.
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant, builder)
    handles, X_WP, limits = _AddArmToolAndWall(plant, scene_graph, scenario)
    driver = _AddKukaDriver(builder, scenario, plant, handles.arm, limits)
    _ExportArmState(builder, plant, handles.arm, driver)
    truth = _AddGrindingProcess(builder, scenario, plant, handles, X_WP, faults)
    builder.Connect(plant.get_generalized_contact_forces_output_port(handles.arm),
                    driver.GetInputPort("contact_torque"))
    builder.Connect(truth["process_force_W"], driver.GetInputPort("process_force_W"))
    builder.Connect(truth["process_torque_W"], driver.GetInputPort("process_torque_W"))
    builder.ExportOutput(driver.GetOutputPort("joint_torque_external"), "joint_torque_external")
    _AddForceTorqueSensor(builder, scenario, plant, handles)

    # The tool-mounted camera: rendered when read (the distance block samples
    # it at camera.rate_hz), with its lighting, lens, blur and noise.
    if scenario.camera.enabled:
        X_BC = _CameraPose_BC(scenario, handles.tool_frame.GetFixedPoseInBodyFrame())
        optics = AddCamera(builder, scene_graph, scenario.camera,
                           plant.GetBodyFrameIdOrThrow(handles.tool_body.index()), X_BC)
        builder.ExportOutput(optics.GetOutputPort("rgba"), "camera_rgb")

    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat,
            MeshcatVisualizerParams(role=Role.kIllustration, prefix="illustration"))
        ContactVisualizer.AddToBuilder(
            builder, plant, meshcat,
            ContactVisualizerParams(newtons_per_meter=400.0, newton_meters_per_meter=20.0,
                                    radius=0.004))
        AimCamera(meshcat, scenario)

    diagram = builder.Build()
    diagram.set_name("grinding_station")
    return diagram


def _AddArmToolAndWall(plant: MultibodyPlant, scene_graph, scenario: Scenario):
    """Adds the arm (its joint friction, its start pose checked against its limits), the tool
    and the wall to ``plant`` and finalizes it.

    Returns:
        (the arm and tool handles, X_WP the wall face's pose, the arm's JointLimits).

    Raises:
        ScenarioError: The start pose outside the joint limits (naming the joint).
    """
    handles = AddArmAndTool(plant, scenario)
    arm = handles.arm
    HideFromCamera(plant, scene_graph, arm)
    X_WP = AddWall(plant, scenario)
    for name, c in zip(ARM_JOINTS, scenario.robot.joint_friction_Nms_per_rad, strict=True):
        plant.GetJointByName(name, arm).set_default_damping(c)
    plant.Finalize()
    q0 = StartPose(scenario)
    limits = JointLimits(plant, arm)
    outside = np.flatnonzero((q0 < limits["position_lower"]) | (q0 > limits["position_upper"]))
    if outside.size:
        i = int(outside[0])
        raise ScenarioError(
            f"scenario field 'robot.initial_q_deg[{i}]': {np.degrees(q0[i]):.2f} "
            "deg is outside the joint's limits"
        )
    plant.SetDefaultPositions(arm, q0)
    return handles, X_WP, limits


def _AddKukaDriver(builder: DiagramBuilder, scenario: Scenario, plant: MultibodyPlant, arm,
                   limits: dict) -> EmulatedKukaDriver:
    """Adds the KUKA controller's joint-impedance law and external torques, with its own
    dynamic model, and exports its command inputs."""
    model, model_handles = MakeArmModel(scenario)
    driver = builder.AddNamedSystem("kuka_driver", EmulatedKukaDriver(
        model, model_handles, limits["effort"], scenario.driver.dynamics,
        scenario.driver.compensate_tool_load))
    builder.Connect(plant.get_state_output_port(arm), driver.GetInputPort("state"))
    builder.Connect(driver.GetOutputPort("actuation"), plant.get_actuation_input_port(arm))
    for port, name in (("position_command", "joint_position_command"),
                       ("torque_command", "joint_torque_command"),
                       ("stiffness", "joint_stiffness"),
                       ("damping", "joint_damping")):
        builder.ExportInput(driver.GetInputPort(port), name)
    return driver


def _ExportArmState(builder: DiagramBuilder, plant: MultibodyPlant, arm,
                    driver: EmulatedKukaDriver) -> None:
    """Exports q, v, the drives' torques and the plant's state."""
    # q and v as selections of the state (MatrixGains, not a Demultiplexer:
    # its outputs depend on time, so everything computed from them would be
    # computed again at every event, not only at plant steps).
    for name, port in AddSelectors(builder, plant.get_state_output_port(arm), (
            ("joint_position_measured", 7), ("joint_velocity_estimated", 7))).items():
        builder.ExportOutput(port, name)
    builder.ExportOutput(driver.GetOutputPort("actuation"), "joint_torque_measured")
    builder.ExportOutput(plant.get_state_output_port(arm), "plant_state")


def _AddGrindingProcess(builder: DiagramBuilder, scenario: Scenario, plant: MultibodyPlant,
                        handles, X_WP: RigidTransform, faults) -> dict:
    """Adds the grinding process force (with the cell's faults), exports the contact truth
    and (``removal.enabled``) the removal map; returns the truth's ports by name."""
    cell_faults = [f for f in faults if f.layer == "station"]
    stiffness = None
    if cell_faults:
        stiffness = 1.0 / ContactCompliance(scenario)
    process = builder.AddNamedSystem("grinding_process", GrindingProcess(
        plant, handles.tool_body, handles.tool_frame, handles.disc_geometry, X_WP,
        scenario.tool, wall_stiffness_N_per_m=stiffness))
    if cell_faults:
        schedule = builder.AddNamedSystem("fault_schedule", FaultSchedule(cell_faults))
        builder.Connect(schedule.get_output_port(), process.GetInputPort("fault"))
    builder.Connect(plant.get_contact_results_output_port(),
                    process.GetInputPort("contact_results"))
    builder.Connect(plant.get_body_poses_output_port(), process.GetInputPort("body_poses"))
    builder.Connect(plant.get_body_spatial_velocities_output_port(),
                    process.GetInputPort("body_spatial_velocities"))
    builder.Connect(process.GetOutputPort("applied_spatial_force"),
                    plant.get_applied_spatial_force_input_port())
    truth = AddSelectors(builder, process.GetOutputPort("contact_truth"),
                         CONTACT_TRUTH_LAYOUT, prefix="true_")
    for name, port in truth.items():
        builder.ExportOutput(port, "true_" + name)
    # What the grinding takes off the wall, from the same contact elements.
    if scenario.removal.enabled:
        removal = builder.AddNamedSystem("material_removal", MakeMaterialRemoval(scenario))
        builder.Connect(process.GetOutputPort("contact_elements"),
                        removal.GetInputPort("contact_elements"))
        builder.ExportOutput(removal.GetOutputPort("depth_m"), "true_removal_depth_m")
    return truth


def _AddForceTorqueSensor(builder: DiagramBuilder, scenario: Scenario, plant: MultibodyPlant,
                          handles) -> None:
    """Adds the F/T sensor: the reaction at the sensor-tool weld, sampled, with noise and
    the spindle's vibration; exports ``ft_wrench_S``."""
    ft = scenario.ft_sensor
    ft_period = 1.0 / ft.rate_hz
    noise = builder.AddNamedSystem(
        "ft_noise", RandomSource(RandomDistribution.kGaussian, 6, ft_period))
    std = np.array([ft.torque_noise_std_Nm] * 3 + [ft.force_noise_std_N] * 3)
    noise_gain = builder.AddNamedSystem("ft_noise_gain", MatrixGain(np.diag(std)))
    builder.Connect(noise.get_output_port(), noise_gain.get_input_port())
    sensor = builder.AddNamedSystem(
        "ft_sensor", ForceTorqueSensor(handles.ft_weld.index(), ft.rate_hz))
    builder.Connect(plant.get_reaction_forces_output_port(),
                    sensor.GetInputPort("reaction_forces"))
    disturbance = noise_gain.get_output_port()
    if any(a > 0.0 for a in ft.vibration_force_N) and scenario.tool.spindle_rpm != 0.0:
        vibration = builder.AddNamedSystem("spindle_vibration", SpindleVibration(scenario))
        total = builder.AddNamedSystem("ft_disturbance", Adder(2, 6))
        builder.Connect(disturbance, total.get_input_port(0))
        builder.Connect(vibration.get_output_port(), total.get_input_port(1))
        disturbance = total.get_output_port()
    builder.Connect(disturbance, sensor.GetInputPort("noise"))
    builder.ExportOutput(sensor.GetOutputPort("wrench_S"), "ft_wrench_S")


def HideFromCamera(plant: MultibodyPlant, scene_graph, instance) -> None:
    """Takes the perception role from the visual geometry of ``instance`` (the arm's links).

    The tool camera looks along the tool axis at the wall, the arm behind it,
    so its links never appear in its images (tested pixel for pixel along
    the approach); a geometry the renderer holds costs its pose update at
    every plant step, rendered or not (5-8 % of the contact physics with the
    arm's 11 shapes). Meshcat (illustration) still draws them.
    """
    for index in plant.GetBodyIndices(instance):
        for geometry in plant.GetVisualGeometriesForBody(plant.get_body(index)):
            scene_graph.RemoveRole(plant.get_source_id(), geometry, Role.kPerception)


def InitializeContext(system: Diagram, root_context, scenario: Scenario) -> None:
    """Sets what a default context cannot hold, once, after building: the seed and the lock.

    The one call a closed loop needs after building (``BuildClosedLoop``,
    ``MakeStation``, ``MakeController`` and the LCM loop say so), before the
    Simulator's ``Initialize``: one ``SetRandomContext`` of ``system`` (the
    root diagram, or any diagram in it) from ``scenario.seed``, which seeds
    every random source in it (the F/T noise, the geometric distance's noise)
    from one generator, then, with ``robot.lock_mode: weld``, the locked joint
    of every simulated plant in it (SetRandomContext resets the parameters
    the lock lives in, so it comes second).

    Args:
        system: The diagram to initialize (the root diagram, or a subsystem).
        root_context: The root context of the diagram holding ``system``.
        scenario: The scenario it was built from.
    """
    context = system.GetMyMutableContextFromRoot(root_context)
    system.SetRandomContext(context, RandomGenerator(scenario.seed))
    if scenario.robot.lock_mode != "weld":
        return
    name = ARM_JOINTS[scenario.robot.locked_joint - 1]
    for plant in _Plants(system):
        plant.GetJointByName(name).Lock(plant.GetMyMutableContextFromRoot(root_context))


def _Plants(system) -> list[MultibodyPlant]:
    """The MultibodyPlants inside ``system`` (the simulated cells'; a controller's model is not
    a subsystem)."""
    if isinstance(system, MultibodyPlant):
        return [system]
    if isinstance(system, Diagram):
        return [p for sub in system.GetSystems() for p in _Plants(sub)]
    return []


def MakeStation(scenario: Scenario, *, meshcat: Meshcat | None = None, lcm=None,
                faults=()) -> Diagram:
    """The station the controller talks to: the simulated cell or the LCM interface.

    ``hardware.interface`` chooses: "simulation" builds
    :func:`MakeGrindingStation`, "lcm" the LCM interface to a real arm
    (``grinding.diagrams.lcm_station``). Both export the same
    controller-facing ports (this module's docstring lists the cell's).

    In order: ``LoadScenario``; ``MakeStation`` and ``MakeController``; add
    both to one DiagramBuilder and connect the controller's four command
    outputs to the station's inputs and the station's three measurements
    (``joint_position_measured``, ``joint_velocity_estimated``,
    ``ft_wrench_S``) to the controller, port by port (``BuildClosedLoop``
    does exactly this, plus a logger); build; make a Simulator; then, on its
    root context and before ``Initialize``, call :func:`InitializeContext`
    once: the one ``SetRandomContext`` of the whole diagram from
    ``scenario.seed`` (every noise source, the station's and the
    controller's), and the locked joint (skipping it simulates, with other
    noise than ``grinding-sim``).

    The contact force, three ways: the station's ``true_contact_force_W``
    (simulation only: the wall's force on the disc in W, from the contact
    solver, never seen by the controller); the controller's ``F_normal``
    (F_res: the F/T sensor's wrench, the tool's weight removed, along the
    wall normal, raw) and ``F_filtered`` (its moving average, Eq. 7's
    filter, the force loop's feedback).

    Args:
        scenario: A validated scenario (``LoadScenario``).
        meshcat: For the simulated cell's visualizers (unused on hardware).
        lcm: The bus for the LCM interface; default a DrakeLcm on
            ``hardware.lcm_url``.
        faults: The simulated cell's faults (grinding.cell.faults); none on hardware.

    Returns:
        The station diagram ("grinding_station" or "grinding_lcm_station").
    """
    if scenario.hardware.interface == "simulation":
        return MakeGrindingStation(scenario, meshcat, faults)
    if faults:
        raise ScenarioError("faults are injected into the simulated cell only")
    from grinding.diagrams.lcm_station import MakeLcmStation

    if lcm is None:
        from pydrake.lcm import DrakeLcm

        lcm = DrakeLcm(scenario.hardware.lcm_url)
    return MakeLcmStation(scenario, lcm)
