"""Camera intrinsics and lens distortion in OpenCV's calibration-file format.

The file is what ``cv2.FileStorage`` writes (YAML or XML; OpenCV's own
``calibration.cpp`` sample and most calibration tools write this layout)::

    %YAML 1.2                             # OpenCV 4.x writes "%YAML:1.0": both load
    ---
    image_width: 640
    image_height: 480
    camera_matrix: !!opencv-matrix        # K = [fx 0 cx; 0 fy cy; 0 0 1] [px]
       rows: 3
       cols: 3
       dt: d
       data: [ ... ]
    distortion_coefficients: !!opencv-matrix   # [k1 k2 p1 p2 (k3 (k4 k5 k6 ...))]
       rows: 1
       cols: 5
       dt: d
       data: [ ... ]

Pixel convention: OpenCV's, the centre of the top-left pixel is (0, 0).

A user's real camera plugs in by naming its file in ``camera.calibration_file``.
The simulated camera writes its own file in the same format
(:func:`SimulatedCameraCalibration`, ``python -m grinding.apps.camera_calibration``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from grinding.config import CameraSpec, ScenarioError
from grinding.config.outputs import AtomicPath

# Lengths of a distortion vector that OpenCV's models accept.
DISTORTION_LENGTHS = (4, 5, 8, 12, 14)
FIELD = "camera.calibration_file"


@dataclass
class CameraCalibration:
    """A pinhole camera with lens distortion, in OpenCV's conventions.

    Attributes:
        camera_matrix: K (3, 3) [px].
        distortion_coefficients: (n,) with n in DISTORTION_LENGTHS, [k1 k2 p1 p2 ...].
        image_width, image_height: The image size the calibration is for [px].
    """

    camera_matrix: np.ndarray
    distortion_coefficients: np.ndarray
    image_width: int
    image_height: int


def RendererPrincipalPoint(width: int, height: int, supersampling: int = 1) -> tuple[float, float]:
    """The principal point (cx, cy) of Drake's VTK renders, in OpenCV's pixel convention.

    ``CameraInfo(w, h, fov)`` reports (w/2 - 0.5, h/2 - 0.5), but the image that
    RenderEngineVtk draws is centred half a pixel up and left of that, at
    (w/2 - 1, h/2 - 1) (measured: an edge on the optical axis falls on the
    boundary of pixels w/2 - 1 and w/2; ``tests/perception/test_camera_distance.py``
    checks it). Rendering at ``supersampling`` times the size and averaging
    N x N blocks maps a high-resolution coordinate X to (X - (N - 1) / 2) / N.

    Args:
        width, height: The delivered image size [px].
        supersampling: N, the render's scale factor (>= 1).

    Returns:
        (cx, cy) [px].
    """
    n = int(supersampling)
    shift = (n + 1) / (2.0 * n)
    return width / 2.0 - shift, height / 2.0 - shift


def SimulatedCameraCalibration(camera: CameraSpec) -> CameraCalibration:
    """The calibration of the simulated camera: its pinhole, renderer offset and lens."""
    f = camera.height / 2.0 / math.tan(math.radians(camera.fov_y_deg) / 2.0)
    cx, cy = RendererPrincipalPoint(camera.width, camera.height, camera.supersampling)
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    return CameraCalibration(K, np.array(camera.distortion_coefficients, float),
                             camera.width, camera.height)


def UndistortPoints(points_px: np.ndarray, K: np.ndarray, dist: np.ndarray,
                    P: np.ndarray | None = None) -> np.ndarray:
    """Ideal (undistorted) coordinates of image points, iterated to convergence.

    cv2.undistortPoints with 40 iterations (its default 5 leaves up to a few
    hundredths of a pixel at the image's corners).

    Args:
        points_px: (M, 2) or (M, 1, 2) pixel coordinates.
        K, dist: The camera matrix and distortion coefficients.
        P: If given, the result is projected with it (pixels), else normalised
            coordinates (x/z, y/z).

    Returns:
        (M, 2).
    """
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)
    pts = np.asarray(points_px, np.float64).reshape(-1, 1, 2)
    P = np.eye(3) if P is None else np.asarray(P, np.float64)
    return cv2.undistortPoints(pts, K, dist, R=None, P=P, criteria=criteria).reshape(-1, 2)


def WriteCalibration(path: str | Path, calibration: CameraCalibration) -> Path:
    """Writes ``calibration`` with cv2.FileStorage (YAML, or XML for a .xml name), atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with AtomicPath(path) as tmp:  # the temporary keeps the suffix FileStorage reads
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
        if not fs.isOpened():
            raise ScenarioError(f"cannot write the camera calibration file {path}")
        fs.write("image_width", int(calibration.image_width))
        fs.write("image_height", int(calibration.image_height))
        fs.write("camera_matrix", np.asarray(calibration.camera_matrix, float))
        fs.write("distortion_coefficients",
                 np.asarray(calibration.distortion_coefficients, float).reshape(1, -1))
        fs.release()
    return path


def _fail(path: Path, message: str) -> ScenarioError:
    return ScenarioError(f"scenario field '{FIELD}': {path}: {message}")


def LoadCalibration(path: str | Path, image_size: tuple[int, int] | None = None
                    ) -> CameraCalibration:
    """Reads an OpenCV calibration file and checks it.

    Args:
        path: A YAML or XML file as cv2.FileStorage writes it.
        image_size: (width, height) of the camera's images [px]; the file must
            be for that size (None: not checked).

    Returns:
        The calibration.

    Raises:
        ScenarioError: One line naming the file and what is wrong with it
            (missing, unreadable, a missing or malformed entry, a size mismatch).
    """
    path = Path(path)
    if not path.is_file():
        raise _fail(path, "file not found")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        opened = fs.isOpened()
    except (cv2.error, SystemError) as e:  # OpenCV's parser raises either
        cause = e.__cause__ if isinstance(e, SystemError) and e.__cause__ else e
        lines = [x.strip() for x in str(cause).strip().splitlines() if x.strip()]
        detail = f" ({lines[-1].split('error: ')[-1]})" if lines else ""
        raise _fail(path, f"not an OpenCV FileStorage file{detail}") from None
    if not opened:
        raise _fail(path, "not an OpenCV FileStorage file")
    try:
        K = fs.getNode("camera_matrix").mat()
        dist = fs.getNode("distortion_coefficients").mat()
        width_node, height_node = fs.getNode("image_width"), fs.getNode("image_height")
        width = width_node.real() if width_node.isReal() or width_node.isInt() else None
        height = height_node.real() if height_node.isReal() or height_node.isInt() else None
    finally:
        fs.release()
    if K is None:
        raise _fail(path, "no 'camera_matrix' (a 3x3 opencv-matrix)")
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise _fail(path, f"'camera_matrix' must be a finite 3x3 matrix, got shape {K.shape}")
    if not (K[0, 0] > 0 and K[1, 1] > 0 and np.allclose(K[2], [0, 0, 1])
            and K[1, 0] == 0 and K[0, 1] >= 0):
        raise _fail(path, "'camera_matrix' is not [fx s cx; 0 fy cy; 0 0 1] with fx, fy > 0")
    if dist is None:
        raise _fail(path, "no 'distortion_coefficients' (an opencv-matrix)")
    dist = dist.reshape(-1).astype(float)
    if dist.size not in DISTORTION_LENGTHS or not np.all(np.isfinite(dist)):
        raise _fail(path, f"'distortion_coefficients' must hold {DISTORTION_LENGTHS} finite "
                          f"numbers, got {dist.size}")
    if width is None or height is None:
        raise _fail(path, "no 'image_width' / 'image_height'")
    if width != int(width) or height != int(height) or width < 1 or height < 1:
        raise _fail(path, f"bad image size {width} x {height}")
    width, height = int(width), int(height)
    if image_size is not None and (width, height) != tuple(int(v) for v in image_size):
        raise _fail(path, f"is for {width} x {height} images, the camera gives "
                          f"{image_size[0]} x {image_size[1]}")
    if not (0 <= K[0, 2] < width and 0 <= K[1, 2] < height):
        raise _fail(path, f"principal point ({K[0, 2]}, {K[1, 2]}) lies outside the image")
    return CameraCalibration(K.astype(float), dist, width, height)


def CameraCalibrationFor(camera: CameraSpec) -> CameraCalibration:
    """The calibration the controller uses: the scenario's file, or the simulated camera's.

    Raises:
        ScenarioError: The file is missing or wrong (see :func:`LoadCalibration`).
    """
    if camera.calibration_file:
        from grinding.config import ResolveModelPath

        return LoadCalibration(ResolveModelPath(camera.calibration_file),
                               (camera.width, camera.height))
    return SimulatedCameraCalibration(camera)
