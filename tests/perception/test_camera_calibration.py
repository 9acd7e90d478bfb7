"""grinding.perception.camera_calibration: calibration files and the simulated camera's."""

import math

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from conftest import quiet_scenario
from grinding.apps.sim import main
from grinding.cell.camera_sim import CameraRig, ToolPoseOnWall
from grinding.config import ScenarioError
from grinding.perception.camera_calibration import (
    CameraCalibration,
    CameraCalibrationFor,
    LoadCalibration,
    RendererPrincipalPoint,
    SimulatedCameraCalibration,
    WriteCalibration,
)
from grinding.perception.camera_distance import (
    CameraPose_TC,
    EdgePoints,
    FitLine,
    Grey,
    MarkerObjectPoints,
)


def _scenario(*overrides):
    return quiet_scenario("camera.enabled=true", *overrides, name="Short")


@pytest.mark.parametrize("suffix", ["yaml", "xml"])
def test_calibration_file_round_trip(tmp_path, suffix):
    s = _scenario()
    calibration = SimulatedCameraCalibration(s.camera)
    path = WriteCalibration(tmp_path / f"camera.{suffix}", calibration)
    assert "camera_matrix" in path.read_text()
    loaded = LoadCalibration(path, (s.camera.width, s.camera.height))
    assert np.allclose(loaded.camera_matrix, calibration.camera_matrix)
    assert np.allclose(loaded.distortion_coefficients, s.camera.distortion_coefficients)
    # The scenario names it: the controller loads it instead of its own.
    s.camera.calibration_file = str(path)
    assert np.allclose(CameraCalibrationFor(s.camera).camera_matrix, calibration.camera_matrix)
    # The simulated pinhole: f = (h / 2) / tan(fov / 2).
    f = s.camera.height / 2 / math.tan(math.radians(s.camera.fov_y_deg) / 2)
    assert calibration.camera_matrix[0, 0] == pytest.approx(f)


def test_calibration_file_in_opencv_4_layout_loads(tmp_path):
    """A file as OpenCV 4.x's calibration sample writes it (a user's real camera)."""
    path = _write_text(tmp_path / "camera.yml", """%YAML:1.0
---
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 600., 0., 321.5, 0., 601., 238.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -0.1, 0.05, 0.001, -0.002, 0. ]
""")
    c = LoadCalibration(path, (640, 480))
    assert np.allclose(c.camera_matrix, [[600, 0, 321.5], [0, 601, 238.5], [0, 0, 1]])
    assert np.allclose(c.distortion_coefficients, [-0.1, 0.05, 0.001, -0.002, 0.0])


def _write_text(path, text):
    path.write_text(text)
    return path


@pytest.mark.parametrize("case, expected", [
    ("missing", "file not found"),
    ("garbage", "not an OpenCV FileStorage file"),
    ("no_matrix", "no 'camera_matrix'"),
    ("bad_matrix", "camera_matrix"),
    ("bad_distortion", "distortion_coefficients"),
    ("wrong_size", "is for 1280 x 960 images, the camera gives 640 x 480"),
])
def test_wrong_calibration_file_is_a_clear_error(tmp_path, case, expected):
    s = _scenario()
    good = SimulatedCameraCalibration(s.camera)
    path = tmp_path / "camera.yaml"
    if case == "garbage":
        _write_text(path, "this is: [not, a calibration\n")
    elif case == "no_matrix":
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        fs.write("image_width", 640)
        fs.release()
    elif case == "bad_matrix":
        WriteCalibration(path, CameraCalibration(np.eye(2), good.distortion_coefficients,
                                                 640, 480))
    elif case == "bad_distortion":
        WriteCalibration(path, CameraCalibration(good.camera_matrix, np.zeros(3), 640, 480))
    elif case == "wrong_size":
        WriteCalibration(path, CameraCalibration(good.camera_matrix * [[2], [2], [1]],
                                                 good.distortion_coefficients, 1280, 960))
    with pytest.raises(ScenarioError) as error:
        LoadCalibration(path, (s.camera.width, s.camera.height))
    message = str(error.value)
    assert "camera.calibration_file" in message and expected in message
    assert "\n" not in message


def test_cli_rejects_a_wrong_calibration_file_with_exit_2(tmp_path, capsys):
    bad = _write_text(tmp_path / "camera.yaml", "%YAML:1.0\n---\nimage_width: 640\n")
    code = main(["--scenario-name", "Short", "--distance", "camera", "--quiet",
                 "--set", f"camera.calibration_file={bad}", "--out", str(tmp_path / "run")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "camera.calibration_file" in err[0]


def test_simulated_calibration_matches_the_render():
    """The marker's edges fall where the calibration projects them (to 0.15 px).

    An ideal camera (no lens, blur, noise, headlight) sees the marker
    frontally: its black square's four edges, located from sub-pixel edge
    points, against the projection of the true corners with the simulated
    calibration, whose principal point is half a pixel off Drake's
    CameraInfo (w/2 - 0.5, h/2 - 0.5).
    """
    s = _scenario("camera.distortion_coefficients=[0, 0, 0, 0, 0]", "camera.blur_sigma_px=0",
                  "camera.image_noise_std=0", "camera.lighting=headlight")
    rig = CameraRig(s)
    # Slightly rolled, so the edges are not aligned with the pixel grid.
    X_PT = ToolPoseOnWall(s, 0.03) @ RigidTransform(RotationMatrix.MakeZRotation(
        np.radians(7.0)), np.zeros(3))
    grey = Grey(rig.Image(X_PT))
    m = s.wall.marker
    X_CM = (X_PT @ CameraPose_TC(s.camera)).inverse() @ RigidTransform(
        [m.position_m[0], m.position_m[1], m.thickness_m])
    K = rig.calibration.camera_matrix
    p = np.array([X_CM.multiply(q) for q in MarkerObjectPoints(m.side_m)])
    corners = (K @ p.T).T
    corners = corners[:, :2] / corners[:, 2:]
    centre = corners.mean(axis=0)
    offsets = []
    for i in range(4):
        a, b = corners[i], corners[(i + 1) % 4]
        pts = EdgePoints(grey, a, b, centre)
        assert len(pts) > 50
        n, c, _ = FitLine(pts)
        offsets.append(np.mean(np.abs(n @ np.array([a, b]).T - c)))
    assert max(offsets) < 0.15
    assert RendererPrincipalPoint(640, 480) == (319.0, 239.0)
    assert RendererPrincipalPoint(640, 480, 2) == (319.25, 239.25)
