"""The camera distance: the ArUco D_wall, the camera block and the loop (calibration files:
tests/perception/test_camera_calibration.py; the simulated camera: tests/cell/test_camera_sim.py).

Frames are rendered with grinding.cell.camera_sim.CameraRig (the wall, its marker
and the tool as a free body: no arm to simulate) at the scenario's realistic
settings (workshop lighting, lens distortion, blur, noise), unless a test says
otherwise.
"""

import math

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageRgba8U

from conftest import quiet_scenario
from grinding.cell.camera_sim import CameraRig, ToolPoseOnWall
from grinding.config import ScenarioError
from grinding.control.trajectory import HoldClock, PathTrajectory, TrajectoryGenerator
from grinding.evaluation.run import RunScenario
from grinding.model.cell_model import DiscWallDistance
from grinding.perception.camera_distance import (
    ApproachMustStop,
    CameraDistance,
    CameraPose_TC,
    CameraWallDistance,
    DetectMarker,
    EdgePoints,
    Grey,
    MakeDetector,
    MeasureWallPlane,
)

Z_P = np.array([0.0, 0.0, 1.0])  # the wall's normal in its own frame P


def _scenario(*overrides):
    return quiet_scenario("camera.enabled=true", *overrides, name="Short")


@pytest.fixture(scope="module")
def rig():
    return CameraRig(_scenario())


def _measured_D_wall(scenario, X_PT, plane):
    """D_wall from a measured plane (in C), with the wall's normal, in the wall frame P."""
    X_PC = X_PT @ CameraPose_TC(scenario.camera)
    p_P = X_PC.multiply(plane[1])
    R = scenario.tool.disc_diameter_m / 2
    return DiscWallDistance(X_PT.translation(), X_PT.rotation().matrix()[:, 2], R, p_P, Z_P)


def _measure(rig, X_PT, t=0.0, refinement="edges", image=None):
    s = rig.scenario
    m = s.wall.marker
    image = rig.Image(X_PT, t) if image is None else image
    return MeasureWallPlane(image, MakeDetector(m.dictionary, refinement), rig.calibration,
                            m.id, m.side_m, m.thickness_m, refinement)


# ---------------------------------------------------------------------------
# Calibration files.












# ---------------------------------------------------------------------------
# The simulated camera.






def test_edge_points_locate_a_synthetic_blurred_edge():
    """A straight edge at a known sub-pixel line, area-sampled and blurred."""
    n_px, ss = 80, 16
    angle = np.radians(4.0)
    normal = np.array([np.cos(angle), np.sin(angle)])
    c = 40.37
    # Supersampled: dark (20) where normal . x < c, light (220) beyond.
    y, x = np.mgrid[0:n_px * ss, 0:n_px * ss]
    xy = (np.stack([x, y], -1) + 0.5) / ss - 0.5  # pixel-centre convention
    hi = np.where(xy @ normal < c, 20.0, 220.0)
    image = hi.reshape(n_px, ss, n_px, ss).mean(axis=(1, 3))
    image = cv2.GaussianBlur(image.astype(np.float32), (0, 0), 0.8)
    tangent = np.array([-normal[1], normal[0]])
    foot = c * normal + ((np.array([40.0, 40.0]) - c * normal) @ tangent) * tangent
    a, b = foot + 25 * tangent, foot - 25 * tangent
    pts = EdgePoints(image, a + [0.3, -0.2], b + [-0.4, 0.1], np.array([10.0, 40.0]))
    assert len(pts) > 20
    assert np.abs(pts @ normal - c).max() < 0.03




# ---------------------------------------------------------------------------
# Detection and distance on rendered frames.


@pytest.mark.slow
def test_distance_precision_over_the_approach(rig):
    """<= 1 mm RMS and <= 2 mm max from D_initial to contact, at three tilts."""
    s = rig.scenario
    errors, errors_raw = [], []
    for k, D in enumerate(np.linspace(s.transition.D_initial_m, 0.0, 11)):
        for tilt in ((0.0, 0.0), (2.0, -1.5), (5.0, 0.0)):
            X_PT = ToolPoseOnWall(s, D, tilt)
            image = rig.Image(X_PT, t=k / 30)
            plane = _measure(rig, X_PT, image=image)
            assert plane is not None
            errors.append(_measured_D_wall(s, X_PT, plane) - D)
            raw = _measure(rig, X_PT, refinement="none", image=image)
            if raw is not None:  # the raw detector misses a frame now and then
                errors_raw.append(_measured_D_wall(s, X_PT, raw) - D)
    errors = 1000 * np.array(errors)
    assert np.sqrt(np.mean(errors**2)) <= 1.0
    assert np.abs(errors).max() <= 2.0
    # The images are not trivially perfect: the detector's own corners miss.
    assert np.sqrt(np.mean((1000 * np.array(errors_raw)) ** 2)) > 2 * np.sqrt(
        np.mean(errors**2))


def test_camera_distance_is_the_papers_D_cam_minus_d(rig):
    s = rig.scenario
    X_PT = ToolPoseOnWall(s, 0.02)
    plane = _measure(rig, X_PT)
    D_cam = CameraDistance(*plane)
    assert D_cam - s.camera.d_m == pytest.approx(0.02, abs=1e-3)
    # Untilted, the plane's formula and the paper's agree exactly.
    assert _measured_D_wall(s, X_PT, plane) == pytest.approx(D_cam - s.camera.d_m, abs=1e-4)


def test_frame_without_the_marker(rig):
    s = rig.scenario
    X_PT = ToolPoseOnWall(s, 0.02, p_P=(0.3, -0.3))  # the marker is out of view
    assert _measure(rig, X_PT) is None
    blank = np.full((480, 640), 200, np.uint8)
    assert DetectMarker(blank, MakeDetector(s.wall.marker.dictionary), s.wall.marker.id) is None


@pytest.mark.parametrize("occluder, detected", [
    # A dark box over one corner: ArUco still finds a quad (with a wrong
    # corner, about 23 mm off in D_wall; found in every one of 5 noise
    # frames, a 20 mm box only in some), and the edge fit rejects it.
    (((-0.035, 0.135, 0.005), (0.018, 0.018, 0.002)), True),
    # A strip across one side: ArUco finds nothing.
    (((-0.06, 0.135, 0.005), (0.004, 0.03, 0.002)), False),
])
def test_partially_occluded_marker_gives_no_distance(occluder, detected):
    s = _scenario()
    m = s.wall.marker
    assert np.allclose(m.position_m, [-0.06, 0.11]) and m.side_m == 0.05
    rig = CameraRig(s, occluder_P=occluder)
    X_PT = ToolPoseOnWall(s, 0.02)
    image = rig.Image(X_PT)
    corners = DetectMarker(Grey(image), MakeDetector(m.dictionary), m.id)
    assert (corners is not None) == detected
    assert _measure(rig, X_PT) is None
    if detected:  # without the edge check the distance would be far off
        raw = _measure(rig, X_PT, refinement="none")
        assert abs(_measured_D_wall(s, X_PT, raw) - 0.02) > 0.005


# ---------------------------------------------------------------------------
# The LeafSystem: prediction between frames, validity, losses, the stop.


def _fix_pose(dut, context, X_WT):
    dut.GetInputPort("p_disc_W").FixValue(context, X_WT.translation())
    dut.GetInputPort("R_WT").FixValue(context, X_WT.rotation().matrix().ravel())


def _image(rgba):
    image = ImageRgba8U(rgba.shape[1], rgba.shape[0])
    image.mutable_data[:] = rgba
    return image


def test_camera_block_predicts_between_frames_and_counts_losses(rig):
    s = rig.scenario
    dut = CameraWallDistance(s, rig.calibration)
    context = dut.CreateDefaultContext()
    X_PT = ToolPoseOnWall(s, 0.03)
    X_WT = rig.X_WP @ X_PT
    _fix_pose(dut, context, X_WT)
    dut.GetInputPort("camera_rgb").FixValue(context, _image(rig.Image(X_PT)))
    dut.GetInputPort("t_impact").FixValue(context, [np.inf])
    assert math.isnan(dut.GetOutputPort("D_wall").Eval(context)[0])  # nothing seen yet
    assert dut.GetOutputPort("stop_approach").Eval(context)[0] == 0.0  # t = 0: not yet late
    context.SetTime(0.2)  # still nothing seen after max_measurement_age_s: stop
    assert dut.GetOutputPort("stop_approach").Eval(context)[0] == 1.0
    context.SetTime(0.0)
    simulator = Simulator(dut, context)
    simulator.Initialize()  # the first frame, at t = 0
    assert dut.GetOutputPort("D_wall").Eval(context)[0] == pytest.approx(0.03, abs=1e-3)
    assert dut.GetOutputPort("distance_valid").Eval(context)[0] == 1.0
    assert dut.GetOutputPort("stop_approach").Eval(context)[0] == 0.0
    D0 = dut.GetOutputPort("D_wall").Eval(context)[0]
    # Between frames the arm moves 2 mm toward the wall: predicted, not held.
    n_W = rig.X_WP.rotation().matrix()[:, 2]
    _fix_pose(dut, context, RigidTransform(X_WT.rotation(), X_WT.translation() - 0.002 * n_W))
    assert dut.GetOutputPort("D_wall").Eval(context)[0] == pytest.approx(D0 - 0.002, abs=1e-9)
    # The marker is lost (a blank frame): counted, the distance goes on from
    # the arm's motion, valid for max_measurement_age_s, then the approach stops.
    dut.GetInputPort("camera_rgb").FixValue(context, _image(np.full((480, 640, 4), 90,
                                                                    np.uint8)))
    simulator.AdvanceTo(0.1)  # frames at 1/30, 2/30, 3/30 s
    lost = dut.GetOutputPort("marker_lost_frames").Eval(context)[0]
    assert lost == 3
    assert dut.GetOutputPort("D_wall").Eval(context)[0] == pytest.approx(D0 - 0.002, abs=1e-9)
    assert dut.GetOutputPort("distance_valid").Eval(context)[0] == 1.0
    simulator.AdvanceTo(0.2)
    assert dut.GetOutputPort("distance_valid").Eval(context)[0] == 0.0
    assert dut.GetOutputPort("measurement_age_s").Eval(context)[0] == pytest.approx(0.2)
    assert dut.GetOutputPort("stop_approach").Eval(context)[0] == 1.0
    # After the contact latch the camera is no longer read (no loss counted).
    dut.GetInputPort("t_impact").FixValue(context, [0.15])
    lost = dut.GetOutputPort("marker_lost_frames").Eval(context)[0]
    simulator.AdvanceTo(0.4)
    assert dut.GetOutputPort("marker_lost_frames").Eval(context)[0] == lost
    assert dut.GetOutputPort("stop_approach").Eval(context)[0] == 0.0


def test_wrong_image_size_counts_as_lost(rig):
    dut = CameraWallDistance(rig.scenario, rig.calibration)
    context = dut.CreateDefaultContext()
    _fix_pose(dut, context, rig.X_WP @ ToolPoseOnWall(rig.scenario, 0.03))
    dut.GetInputPort("camera_rgb").FixValue(context, ImageRgba8U(320, 240))
    dut.GetInputPort("t_impact").FixValue(context, [np.inf])
    Simulator(dut, context).Initialize()
    assert dut.GetOutputPort("marker_lost_frames").Eval(context)[0] == 1.0


@pytest.mark.parametrize("t_impact, valid, D_wall, stop", [
    (np.inf, True, 0.03, False),  # seen: go on
    (np.inf, False, 0.03, True),  # lost far from the wall: stop
    (np.inf, False, math.nan, True),  # never seen: stop
    (np.inf, False, 0.003, False),  # lost near the wall: go on, F/T latches
    (2.0, False, 0.03, False),  # in contact: the force loop owns the normal
])
def test_approach_must_stop(t_impact, valid, D_wall, stop):
    assert ApproachMustStop(t_impact, valid, D_wall, 0.005) is stop




def test_hold_clock_slows_to_a_stop_and_restarts():
    tau, s = 0.0, 1.0
    for _ in range(10):  # running: tau follows t
        tau, s, s_dot = HoldClock(tau, s, 0.01, False, 0.2)
    assert (tau, s, s_dot) == (pytest.approx(0.1), 1.0, 0.0)
    for _ in range(30):  # held: s ramps to 0 in 0.2 s, tau advances by its area
        tau, s, _ = HoldClock(tau, s, 0.01, True, 0.2)
    assert s == 0.0 and tau == pytest.approx(0.1 + 0.5 * 0.2)
    tau, s, s_dot = HoldClock(tau, s, 0.01, False, 0.2)
    assert s == pytest.approx(0.05) and s_dot == pytest.approx(5.0)


def test_trajectory_pauses_while_held():
    path = PathTrajectory(np.array([[0.0, 0, 0], [0.1, 0, 0]]), 0.015, 0.1, 1.0)
    dut = TrajectoryGenerator(path, 500.0, hold_input=True)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("hold").FixValue(context, [0.0])
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(2.0)
    r_free = dut.GetOutputPort("r_d").Eval(context).copy()
    assert np.allclose(r_free, path.eval(2.0 - 0.002)[0], atol=1e-9)  # unheld: the path
    dut.GetInputPort("hold").FixValue(context, [1.0])
    simulator.AdvanceTo(2.5)
    r_held = dut.GetOutputPort("r_d").Eval(context).copy()
    simulator.AdvanceTo(3.0)
    assert np.allclose(dut.GetOutputPort("r_d").Eval(context), r_held)  # stopped
    assert np.allclose(dut.GetOutputPort("r_d_dot").Eval(context), 0.0)
    assert r_held[0] < path.eval(2.5)[0][0]  # behind the unheld path
    dut.GetInputPort("hold").FixValue(context, [0.0])
    simulator.AdvanceTo(3.5)
    assert dut.GetOutputPort("r_d").Eval(context)[0] > r_held[0]  # moving again


# ---------------------------------------------------------------------------
# The closed loop on the camera distance.


@pytest.mark.slow
def test_closed_loop_on_the_camera_distance():
    """Short: the approach and the first contact on the camera's D_wall.

    The impact bounds are the controller issue's (test_closed_loop's for the
    geometric distance). The run stops 0.6 s after the contact latch would at
    the latest (the path's dwell), enough for the impact window.
    """
    s = _scenario()
    m, log = RunScenario(s, out_dir=None, replay=False, figures=False, progress=False,
                         duration_s=8.6, distance="camera")
    assert m["failure"].startswith("the run ended at 8.600 s, before the path's end")
    assert m.get("safety_stop") is None  # no safety trip (a lost distance would be one)
    assert math.isfinite(m["first_contact_time_s"]) and math.isfinite(m["impact_time_s"])
    # The controller issue's impact bound holds on the camera's distance too.
    assert m["impact_overshoot_N"] <= 2.0
    assert m["contact_force_max_N"] <= 1.05 * s.task.force_N
    assert m["wall_distance_error_rms_mm"] <= 1.0
    assert m["wall_distance_error_max_mm"] <= 2.0
    assert m["marker_lost_frames"] == 0
    # The distance the transition saw came from the camera (valid before contact).
    before = log["t"] < m["impact_time_s"]
    assert np.all(log["distance_valid"][before] == 1.0)


@pytest.mark.parametrize("override, field", [
    ("camera.lighting=sunny", "camera.lighting"),
    ("camera.supersampling=0", "camera.supersampling"),
    ("camera.corner_refinement=magic", "camera.corner_refinement"),
    ("camera.distortion_coefficients=[0.1, 0]", "camera.distortion_coefficients"),
    ("camera.image_noise_std=-1", "camera.image_noise_std"),
    ("camera.max_measurement_age_s=0.01", "camera.max_measurement_age_s"),
    ("wall.marker.thickness_m=0", "wall.marker.thickness_m"),
    ("camera.frames_averaged=0", "camera.frames_averaged"),
])
def test_camera_scenario_fields_are_validated(override, field):
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        _scenario(override)


def test_the_cameras_stop_reaches_the_path_on_its_own_tick():
    """A lost marker stops the approach before the supervisor's next tick (C++ max of both)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.sensors import ImageRgba8U

    from grinding.diagrams.controller import MakeController
    from grinding.diagrams.station import InitializeContext
    from grinding.model.kinematics import StartPose

    s = quiet_scenario("camera.enabled=true", name="Short")
    dut = MakeController(s, distance="camera")
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    InitializeContext(dut, context, s)
    dut.GetInputPort("joint_position_measured").FixValue(context, StartPose(s))
    dut.GetInputPort("joint_velocity_estimated").FixValue(context, np.zeros(7))
    dut.GetInputPort("ft_wrench_S").FixValue(context, np.zeros(6))
    dut.GetInputPort("camera_rgb").FixValue(context, ImageRgba8U(s.camera.width,
                                                                 s.camera.height))
    simulator.Initialize()
    hold = dut.GetSubsystemByName("hold_path")  # the trajectory's hold input
    supervisor = dut.GetSubsystemByName("safety")
    age = s.camera.max_measurement_age_s
    simulator.AdvanceTo(age + 1e-4)  # no marker in a blank image: the distance is lost
    assert dut.GetOutputPort("stop_approach").Eval(context)[0] == 1.0
    assert supervisor.GetOutputPort("hold_path").Eval(
        supervisor.GetMyContextFromRoot(context))[0] == 0.0  # its next tick is to come
    assert hold.get_output_port().Eval(hold.GetMyContextFromRoot(context))[0] == 1.0
