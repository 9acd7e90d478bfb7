"""The simulated grinding cell: ports, the arm at rest, F/T, contact, camera (the driver:
tests/cell/test_kuka_driver.py)."""

import numpy as np
import pytest
from pydrake.geometry import Role
from pydrake.math import RigidTransform
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator

from conftest import contact_pose, quiet_scenario
from grinding.cell.ft_sensor import WrenchOnSensor
from grinding.diagrams.station import InitializeContext, MakeGrindingStation
from grinding.evaluation.metrics import CentreOfPressure
from grinding.model.aruco_marker import DetectMarkerIds
from grinding.model.cell_model import ARM_JOINTS, MakeArmModel, WallFacePose
from grinding.model.kinematics import SolveToolOnWall, StartPose

G = np.array([0.0, 0.0, -9.81])
INPUTS = ["joint_position_command", "joint_torque_command", "joint_stiffness",
          "joint_damping"]
OUTPUTS = ["joint_position_measured", "joint_velocity_estimated", "joint_torque_measured",
           "joint_torque_external", "ft_wrench_S"]


def _start(scenario, q_cmd, tau=None, k=None, zeta=None):
    station = MakeGrindingStation(scenario)
    context = station.CreateDefaultContext()
    InitializeContext(station, context, scenario)
    fixed = dict(zip(INPUTS, (q_cmd, np.zeros(7) if tau is None else tau,
                              np.zeros(7) if k is None else k,
                              np.zeros(7) if zeta is None else zeta), strict=True))
    for name, value in fixed.items():
        station.GetInputPort(name).FixValue(context, value)
    return station, context, Simulator(station, context)


def _tool_mass(scenario):
    return scenario.tool.spindle_mass_kg + scenario.tool.disc_mass_kg


def test_ports_are_named_as_the_hardware_interface():
    s = quiet_scenario("camera.enabled=true")
    station = MakeGrindingStation(s)
    for name in INPUTS:
        assert station.GetInputPort(name).size() == 7
    for name in OUTPUTS:
        assert station.HasOutputPort(name)
    assert station.GetOutputPort("ft_wrench_S").size() == 6
    assert station.HasOutputPort("camera_rgb")
    assert not MakeGrindingStation(quiet_scenario()).HasOutputPort("camera_rgb")






def test_arm_holds_its_pose_with_gravity_compensated_by_the_driver():
    """Zero joint stiffness: only the driver's f_dyn holds the arm up."""
    s = quiet_scenario()
    q0 = StartPose(s)
    station, context, sim = _start(s, q0)
    p0 = station.GetOutputPort("true_disc_position_W").Eval(context).copy()
    sim.AdvanceTo(2.0)
    p1 = station.GetOutputPort("true_disc_position_W").Eval(context)
    assert np.linalg.norm(p1 - p0) < 1e-3
    # The same without the driver's compensation falls: the test can fail.
    station, context, sim = _start(quiet_scenario(), q0)
    station.GetInputPort("joint_torque_command").FixValue(
        context, -_GravityCompensation(s, q0))
    sim.AdvanceTo(0.3)
    p2 = station.GetOutputPort("true_disc_position_W").Eval(context)
    assert np.linalg.norm(p2 - p0) > 0.01


def _GravityCompensation(s, q):
    model, _ = MakeArmModel(s)
    mc = model.CreateDefaultContext()
    model.SetPositions(mc, q)
    return -model.CalcGravityGeneralizedForces(mc)


def test_uncompensated_tool_sags_by_its_gravity_over_the_stiffness():
    s = quiet_scenario("driver.compensate_tool_load=false")
    q0 = StartPose(s)
    # Stiff positioning joints, softer wrist: the driver's law is explicit in
    # the plant's step, so k / M_jj must stay well below (2 / time_step)^2.
    k = np.array([3000.0, 3000.0, 3000.0, 3000.0, 300.0, 300.0, 30.0])
    station, context, sim = _start(s, q0, k=k, zeta=np.full(7, 1.0))
    sim.AdvanceTo(2.0)
    q = station.GetOutputPort("joint_position_measured").Eval(context)
    # Independent: the tool's gravity torque at q0 is the spring's k (q0 - q).
    arm, _ = MakeArmModel(s, with_tool=False)
    full, _ = MakeArmModel(s)
    ca, cf = arm.CreateDefaultContext(), full.CreateDefaultContext()
    arm.SetPositions(ca, q)
    full.SetPositions(cf, q)
    tau_tool = full.CalcGravityGeneralizedForces(cf) - arm.CalcGravityGeneralizedForces(ca)
    assert np.abs(tau_tool).max() > 1.0
    assert np.allclose(k * (q0 - q), -tau_tool, atol=0.02)


def test_ft_sensor_reads_the_tool_weight_at_rest():
    s = quiet_scenario()
    q0 = StartPose(s)
    station, context, sim = _start(s, q0, k=np.full(7, 500.0), zeta=np.full(7, 1.0))
    sim.AdvanceTo(0.5)
    w = station.GetOutputPort("ft_wrench_S").Eval(context)
    model, h = MakeArmModel(s)
    mc = model.CreateDefaultContext()
    model.SetPositions(mc, station.GetOutputPort("joint_position_measured").Eval(context))
    X_WS = model.CalcRelativeTransform(mc, model.world_frame(), h.sensor_frame)
    # Independent: the tool (spindle + disc) hangs on S: its weight, and the
    # moment of its weight about So.
    m = _tool_mass(s)
    f_W = X_WS.rotation() @ w[3:]
    assert np.allclose(f_W, m * G, atol=0.05)
    p_SoTcm_W = X_WS.rotation() @ np.array([0, 0, _tool_com_past_S(s)])
    assert np.allclose(X_WS.rotation() @ w[:3], np.cross(p_SoTcm_W, m * G), atol=0.01)
    assert np.allclose(WrenchOnSensor(np.ones(6)), -np.ones(6))


def _tool_com_past_S(s):
    t = s.tool
    m_sp, m_d = t.spindle_mass_kg, t.disc_mass_kg
    return (m_sp * t.spindle_com_m + m_d * (t.tool_length_m - t.disc_thickness_m / 2)) / (
        m_sp + m_d)


def test_ft_noise_has_the_scenario_std():
    s = quiet_scenario("ft_sensor.force_noise_std_N=2.0", "ft_sensor.torque_noise_std_Nm=0")
    q0 = StartPose(s)
    station, context, sim = _start(s, q0, k=np.full(7, 500.0), zeta=np.full(7, 1.0))
    samples = []
    for i in range(1, 401):
        sim.AdvanceTo(0.2 + i * 1e-3)
        samples.append(station.GetOutputPort("ft_wrench_S").Eval(context)[3:].copy())
    samples = np.array(samples)
    std = samples.std(axis=0)
    assert np.all((std > 1.6) & (std < 2.4))


def _press(s, F, k):
    """The disc flat on the wall, pushed by a feed-forward torque J^T (-F n)."""
    q_c = contact_pose(s)
    s.robot.initial_q_deg = list(np.degrees(q_c))
    model, h = MakeArmModel(s)
    mc = model.CreateDefaultContext()
    model.SetPositions(mc, q_c)
    W = model.world_frame()
    J = model.CalcJacobianTranslationalVelocity(mc, JacobianWrtVariable.kV, h.tool_frame,
                                                np.zeros(3), W, W)
    n = WallFacePose(s.wall).rotation().matrix()[:, 2]
    station, context, sim = _start(s, q_c, tau=J.T @ (-F * n), k=k, zeta=np.full(7, 0.7))
    return station, context, sim, model, mc, h, n


@pytest.mark.parametrize("solver", ["sap", "lagged"])
def test_pressing_flat_on_the_wall_gives_the_force(solver):
    """A feed-forward push of F along -n through the driver; no process force."""
    F = 80.0
    s = quiet_scenario("tool.tangential_force_coefficient=0",
                       f"plant.discrete_contact_approximation={solver}")
    # Soft positioning joints: their springs would take part of the push.
    k = np.array([30, 30, 2000, 30, 10, 10, 10.0])
    station, context, sim, model, mc, h, n = _press(s, F, k)
    W = model.world_frame()
    m = _tool_mass(s)
    N_contact, N_ft = [], []
    for t in np.arange(0.005, 1.5001, 0.005):
        sim.AdvanceTo(t)
        N_contact.append(station.GetOutputPort("true_contact_force_W").Eval(context) @ n)
        w = station.GetOutputPort("ft_wrench_S").Eval(context)
        model.SetPositions(mc, station.GetOutputPort("joint_position_measured").Eval(context))
        R_WS = model.CalcRelativeTransform(mc, W, h.sensor_frame).rotation()
        # The sensor carries the wall's push plus the tool's weight.
        N_ft.append((R_WS @ w[3:] - m * G) @ n)
    N_contact, N_ft = np.array(N_contact), np.array(N_ft)
    settled = slice(100, None)  # after 0.5 s
    assert np.all(np.abs(N_contact[settled] - F) < 0.02 * F)
    assert np.all(np.abs(N_ft[settled] - F) < 0.02 * F)
    # Never a loss of contact, no bounce: once the step push has compressed
    # the wall (50 ms), the force stays well above zero.
    assert N_contact[10:].min() > 0.5 * F
    assert np.ptp(N_contact[settled]) < 0.01 * F


def _ContactForceAt(s, q, wall_as_box: bool) -> tuple[float, float]:
    """The wall's normal force on the disc at q and the contact's area, in a
    continuous plant (contact from the state itself), the wall collision as
    AddWall makes it or as the compliant box of the wall's size."""
    from pydrake.geometry import AddCompliantHydroelasticProperties, Box, ProximityProperties
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.framework import DiagramBuilder

    from grinding.model.cell_model import AddArmAndTool, AddWall

    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=0.0, contact_model="hydroelastic_with_fallback",
        contact_surface_representation="polygon"), builder)
    h = AddArmAndTool(plant, s)
    if wall_as_box:  # the independent model: Drake's compliant box
        X_WP = WallFacePose(s.wall)
        w, height, thick = s.wall.size_m
        props = ProximityProperties()
        AddCompliantHydroelasticProperties(thick, s.wall.hydroelastic_modulus_Pa, props)
        plant.RegisterCollisionGeometry(
            plant.world_body(), X_WP @ RigidTransform([0, 0, -thick / 2]),
            Box(w, height, thick), "box", props)
    else:
        X_WP = AddWall(plant, s, with_marker=False)
    plant.Finalize()
    diagram = builder.Build()
    pc = plant.GetMyMutableContextFromRoot(diagram.CreateDefaultContext())
    plant.SetPositions(pc, h.arm, q)
    results = plant.get_contact_results_output_port().Eval(pc)
    assert results.num_hydroelastic_contacts() == 1
    info = results.hydroelastic_contact_info(0)
    n = X_WP.rotation().matrix()[:, 2]
    return abs(float(np.asarray(info.F_Ac_W().translational()) @ n)), \
        info.contact_surface().total_area()


def test_half_space_wall_presses_like_the_compliant_box():
    s = quiet_scenario()
    x, y = s.task.waypoints_m[0]
    areas = {}
    for depth in (0.1e-3, 0.3e-3, 0.6e-3):
        q = contact_pose(s, [x, y, -depth])
        F_half, areas[depth] = _ContactForceAt(s, q, wall_as_box=False)
        F_box, _ = _ContactForceAt(s, q, wall_as_box=True)
        assert F_half > 10.0
        assert F_half == pytest.approx(F_box, rel=1e-3)
    # At the working depth (80 N: about 0.3 mm) the face's polygon covers
    # the disc's face.
    assert areas[0.3e-3] == pytest.approx(np.pi * (s.tool.disc_diameter_m / 2) ** 2, rel=0.01)


def test_process_drag_follows_the_pressure_on_the_disc():
    # The disc pressed on the wall: the drag is a torque about the tool axis,
    # c N r_mean (r_mean = 2/3 R for an even pressure), and a net side force
    # only from the pressure's imbalance, which the centre of pressure
    # measures: for a linear pressure p0 (1 + a x / R) the centre lies R a / 4
    # off the centre and the side force is c N a / 3, at right angles to it
    # (grinding.cell.process_force's closed forms), so |F| = c N 4 d / (3 R).
    s = quiet_scenario()
    k = np.array([2000, 2000, 2000, 2000, 10, 10, 10.0])
    station, context, sim, model, mc, h, n = _press(s, 80.0, k)
    sim.AdvanceTo(0.5)
    F_W = station.GetOutputPort("true_contact_force_W").Eval(context)
    M_W = station.GetOutputPort("true_contact_moment_W").Eval(context)
    N = F_W @ n
    f = station.GetOutputPort("true_process_force_W").Eval(context)
    tau = station.GetOutputPort("true_process_torque_W").Eval(context)
    axis = station.GetOutputPort("true_tool_axis_W").Eval(context)
    c, R = s.tool.tangential_force_coefficient, s.tool.disc_diameter_m / 2
    assert N > 40
    assert abs(f @ n) < 1e-9
    d = CentreOfPressure(F_W[None], M_W[None], n)[0]
    assert np.linalg.norm(d) < 0.3 * R  # pressed nearly evenly
    assert np.linalg.norm(f) == pytest.approx(c * N * 4 * np.linalg.norm(d) / (3 * R),
                                              rel=0.25, abs=0.02 * c * N)
    assert abs(f @ d) < 0.3 * np.linalg.norm(f) * np.linalg.norm(d)  # at right angles
    # The drag opposes the spin (rpm > 0: about +Tz), so its torque is about -Tz.
    assert tau @ axis == pytest.approx(-c * N * 2 * R / 3, rel=0.1)


def test_weld_mode_locks_the_redundant_joint():
    s = quiet_scenario("robot.lock_mode=weld")
    q0 = StartPose(s)
    push = np.zeros(7)
    push[2] = 20.0  # would spin E1 if it were free
    station, context, sim = _start(s, q0, tau=push)
    sim.AdvanceTo(0.5)
    q = station.GetOutputPort("joint_position_measured").Eval(context)
    assert q[2] == pytest.approx(q0[2], abs=1e-9)
    assert ARM_JOINTS[2] == "lwr_joint_3"


def test_camera_sees_the_marker():
    s = quiet_scenario("camera.enabled=true")
    q0 = StartPose(s)
    station, context, sim = _start(s, q0)
    sim.AdvanceTo(0.05)
    image = station.GetOutputPort("camera_rgb").Eval(context)
    rgb = np.asarray(image.data)[..., :3]
    assert rgb.shape == (s.camera.height, s.camera.width, 3)
    assert DetectMarkerIds(rgb, s.wall.marker.dictionary) == [s.wall.marker.id]
    # The detector is not fooled by a wall without the marker.
    blank = np.full_like(rgb, 200)
    assert DetectMarkerIds(blank, s.wall.marker.dictionary) == []


def test_the_camera_never_sees_the_arm_it_does_not_draw(monkeypatch):
    # The station takes the arm's links from the camera's renderer
    # (HideFromCamera); with them drawn, every frame of the approach is the same.
    import grinding.diagrams.station as station_module

    s = quiet_scenario("camera.enabled=true", "camera.image_noise_std=0")
    x, y = s.task.waypoints_m[0]
    poses = [StartPose(s), contact_pose(s), SolveToolOnWall(s, [x, y, 0.05]),
             SolveToolOnWall(s, [x + 0.1, y - 0.05, 0.02])]

    def frames():
        station = MakeGrindingStation(s)
        plant = station.GetSubsystemByName("plant")
        inspector = station.GetSubsystemByName("scene_graph").model_inspector()
        arm = [g for i in plant.GetBodyIndices(plant.GetModelInstanceByName("arm::lwr4plus"))
               for g in plant.GetVisualGeometriesForBody(plant.get_body(i))]
        roles = [sum(inspector.GetProperties(g, role) is not None for g in arm)
                 for role in (Role.kPerception, Role.kIllustration)]
        context = station.CreateDefaultContext()
        InitializeContext(station, context, s)
        out = []
        for q in poses:
            plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
            out.append(np.asarray(station.GetOutputPort("camera_rgb").Eval(context).data).copy())
        return out, roles, len(arm)

    hidden, roles_hidden, n = frames()
    monkeypatch.setattr(station_module, "HideFromCamera", lambda *args: None)
    drawn, roles_drawn, _ = frames()
    assert n > 0 and roles_hidden == [0, n] and roles_drawn == [n, n]  # Meshcat still draws them
    for a, b in zip(hidden, drawn, strict=True):
        np.testing.assert_array_equal(a, b)
    # Not vacuous: the frames differ from pose to pose.
    assert not np.array_equal(hidden[0], hidden[1])


def test_only_drakes_deformable_half_space_notice_is_dropped():
    import logging

    from grinding.model.cell_model import _DeformableHalfSpaceNotice

    def record(message):
        return logging.LogRecord("drake", logging.WARNING, __file__, 0, message, None, None)

    notice = ("Rigid (non-deformable) half spaces are not currently supported for deformable "
              "contact; registration is allowed, but no contact data will be reported.")
    assert any(isinstance(f, _DeformableHalfSpaceNotice)
               for f in logging.getLogger("drake").filters)
    assert not _DeformableHalfSpaceNotice().filter(record(notice))
    assert _DeformableHalfSpaceNotice().filter(record("half spaces elsewhere"))
    assert _DeformableHalfSpaceNotice().filter(record("any other warning"))




