"""D_wall from the camera: the ArUco marker's pose, the wall plane, the disc's distance.

The paper measures the tool-to-wall distance with a camera that sees an ArUco
marker on the wall, D_wall = D_cam - d (Section 2.2). The pipeline:

1. detection: ``cv2.aruco.ArucoDetector`` finds the scenario's marker id
   (:func:`DetectMarker`);
2. corners: the four outer corners of the black square, refined
   (``camera.corner_refinement``): "edges" (default) fits a straight line to
   each side from sub-pixel edge points taken along it, in undistorted
   coordinates, and intersects them (:func:`RefineCornersByEdges`); "subpix"
   is OpenCV's ``cornerSubPix``; "none" keeps the detector's contour corners;
3. pose: ``cv2.solvePnP`` with ``SOLVEPNP_IPPE_SQUARE`` from the camera's
   intrinsics and distortion (:func:`MarkerPose`);
4. the wall plane: the marker's face, moved back by the plate's thickness
   (:func:`WallPlaneInCamera`), taken into the world frame with the arm's
   measured pose and the camera's extrinsic X_TC, and given the wall's normal
   n_W: c = n_W . p_W (:func:`WallOffset`);
5. D_wall: the disc's nearest rim point's distance from that plane,
   n_W . p_disc_W - c - R sin(tilt) (force_sensing.DiscWallDistance); D_cam is
   the camera centre's. With the tool axis along the normal and the camera d
   behind the disc face, D_wall = D_cam - d (the paper's formula); when the
   tool tilts, the camera's lateral offset and the disc's rim both matter,
   and the plane handles them.

Why the normal is the scenario's wall normal and only the offset is measured:
a 5 cm marker seen from 0.12-0.2 m gives its position along the optical axis
to about 0.1 mm, but its orientation only to 0.2-1 deg per frame (a frontal
planar square is the ill-conditioned case of IPPE), and through the 0.11 m
lever between the marker and the disc that costs 1-4 mm RMS of D_wall
(benchmarks/camera_cost.py prints both). The controller already takes the
wall's orientation from the scenario (the force direction, the path); the
measured normal serves as a sanity check (a frame whose marker normal is more
than MAX_NORMAL_DEVIATION_DEG off is rejected).

Between frames (:class:`CameraWallDistance`) the offset c is kept in the world
frame and D_wall is predicted at the controller's rate from the arm's current
measured pose. The wall does not move and the arm's kinematics are exact over
the 33 ms between frames, so the prediction has no lag and no staircase (a
held distance lags by up to v / rate = 0.5 mm at 15 mm/s and 30 Hz, steps S_f
at every frame, and leaves a lost marker's last value frozen).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from grinding.config import CameraSpec, Scenario
from grinding.framework.callback_times import Timed
from grinding.framework.selectors import AddSelectors
from grinding.model.aruco_marker import ArucoDictionary
from grinding.model.cell_model import AverageOffset, DiscWallDistance
from grinding.perception.camera_calibration import CameraCalibration, UndistortPoints

REFINEMENTS = ("edges", "subpix", "none")
# Edge sampling of RefineCornersByEdges.
EDGE_SPAN = (0.12, 0.88)  # the part of each side used (the corners are rounded)
EDGE_HALF_WIDTH_PX = 4.0  # profile half-length across the edge
EDGE_MIN_CONTRAST = 25.0  # grey levels between the black square and the white margin
EDGE_MAX_RESIDUAL_PX = 0.6  # line-fit residual that rejects an edge point
EDGE_MIN_INLIERS = 0.6  # fraction of a side's points that must fit its line


def CameraPose_TC(camera: CameraSpec) -> RigidTransform:
    """X_TC: the camera on the tool, d behind the disc face, offset sideways; Cz = Tz."""
    return RigidTransform([camera.lateral_offset_m[0], camera.lateral_offset_m[1],
                           -camera.d_m])


def MarkerObjectPoints(side_m: float) -> np.ndarray:
    """The marker's corners in its frame M (Mz out of the wall), IPPE_SQUARE's order.

    Top-left, top-right, bottom-right, bottom-left as the image shows them:
    (-s/2, s/2, 0), (s/2, s/2, 0), (s/2, -s/2, 0), (-s/2, -s/2, 0).
    """
    h = side_m / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def MakeDetector(dictionary: str, refinement: str = "edges") -> cv2.aruco.ArucoDetector:
    """An ArucoDetector for ``dictionary``; OpenCV's sub-pixel corners for "subpix"."""
    if refinement not in REFINEMENTS:
        raise ValueError(f"refinement must be one of {REFINEMENTS}, got '{refinement}'")
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = (cv2.aruco.CORNER_REFINE_SUBPIX if refinement == "subpix"
                                     else cv2.aruco.CORNER_REFINE_NONE)
    return cv2.aruco.ArucoDetector(ArucoDictionary(dictionary), params)


def Grey(image: np.ndarray) -> np.ndarray:
    """An 8-bit grey image from a grey, RGB or RGBA one."""
    if image.ndim == 2:
        return image
    code = cv2.COLOR_RGBA2GRAY if image.shape[2] == 4 else cv2.COLOR_RGB2GRAY
    return cv2.cvtColor(np.ascontiguousarray(image), code)


def DetectMarker(grey: np.ndarray, detector: cv2.aruco.ArucoDetector,
                 marker_id: int) -> np.ndarray | None:
    """The four image corners (4, 2) [px] of marker ``marker_id``, or None if not seen.

    A marker seen twice (a reflection, a second print) is ambiguous: None.
    """
    corners, ids, _ = detector.detectMarkers(grey)
    if ids is None:
        return None
    hits = [c for c, i in zip(corners, ids.ravel(), strict=True) if int(i) == marker_id]
    if len(hits) != 1:
        return None
    return hits[0].reshape(4, 2).astype(np.float64)


def EdgePoints(grey: np.ndarray, a: np.ndarray, b: np.ndarray, inside: np.ndarray,
               half_width_px: float = EDGE_HALF_WIDTH_PX) -> np.ndarray:
    """Sub-pixel points of the dark-to-light edge near the segment a-b [px].

    Along the middle of the segment (EDGE_SPAN), grey profiles are sampled
    across it (bilinear, 0.25 px steps, from the dark side ``inside`` to the
    light side). For a blurred step from level lo to hi, the edge's offset e
    from the profile's centre satisfies sum(p - lo) * step = (hi - lo) (H - e)
    with H the half-length: an estimate that uses every sample (robust to
    noise and to the blur's shape). Profiles with less than EDGE_MIN_CONTRAST
    between their ends (a shadow edge, an occluder) are dropped.

    Args:
        grey: The image (uint8 or float).
        a, b: The segment's ends [px].
        inside: A point on the dark side (e.g. the marker's centre) [px].
        half_width_px: H [px].

    Returns:
        (M, 2) edge points [px]; M may be 0.
    """
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 4.0:
        return np.zeros((0, 2))
    d = d / length
    normal = np.array([-d[1], d[0]])
    if normal @ (inside - a) > 0:  # point the normal outward (toward the light side)
        normal = -normal
    n_points = max(8, int(length * (EDGE_SPAN[1] - EDGE_SPAN[0]) / 1.5))
    s = np.linspace(EDGE_SPAN[0], EDGE_SPAN[1], n_points) * length
    step = 0.25
    r = np.arange(-half_width_px, half_width_px + 1e-9, step)
    centres = a + s[:, None] * d
    xy = centres[:, None, :] + r[None, :, None] * normal
    profiles = cv2.remap(grey.astype(np.float32), xy[..., 0].astype(np.float32),
                         xy[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=-1.0)
    inside_img = np.all(profiles >= 0, axis=1)
    lo = profiles[:, :4].mean(axis=1)
    hi = profiles[:, -4:].mean(axis=1)
    contrast = hi - lo
    ok = inside_img & (contrast > EDGE_MIN_CONTRAST)
    frac = np.clip((profiles - lo[:, None]) / np.where(ok, contrast, 1.0)[:, None], -0.5, 1.5)
    # Trapezoid integral of the normalised profile over [-H, H].
    area = (frac.sum(axis=1) - 0.5 * (frac[:, 0] + frac[:, -1])) * step
    offset = half_width_px - area
    ok &= np.abs(offset) < half_width_px - 1.0
    return (centres + offset[:, None] * normal)[ok]


def FitLine(points: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Total least-squares line n . x = c through ``points`` (M, 2); residuals too."""
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    n = vt[1]
    c = float(n @ centre)
    return n, c, points @ n - c


def IntersectLines(n1: np.ndarray, c1: float, n2: np.ndarray, c2: float) -> np.ndarray | None:
    """The point on both lines n . x = c, or None if they are (nearly) parallel."""
    A = np.array([n1, n2])
    if abs(np.linalg.det(A)) < 1e-6:
        return None
    return np.linalg.solve(A, [c1, c2])


def RefineCornersByEdges(grey: np.ndarray, corners_px: np.ndarray,
                         calibration: CameraCalibration) -> np.ndarray | None:
    """The marker's corners from four fitted sides, in undistorted normalised coordinates.

    Each side's edge points (:func:`EdgePoints`) are undistorted
    (``cv2.undistortPoints``: the sides are straight lines only there), a line
    is fitted to them, points farther than EDGE_MAX_RESIDUAL_PX from it are
    dropped and the line refitted; adjacent lines intersect at the corners.

    Args:
        grey: The image.
        corners_px: The detector's corners (4, 2) [px], in IPPE_SQUARE's order.
        calibration: The camera's intrinsics and distortion.

    Returns:
        (4, 2) corners in normalised image coordinates (x/z, y/z), or None if
        a side has too few consistent edge points (occluded, shadowed, blurred).
    """
    K, dist = calibration.camera_matrix, calibration.distortion_coefficients
    f = 0.5 * (K[0, 0] + K[1, 1])
    centre = corners_px.mean(axis=0)
    lines = []
    for i in range(4):
        a, b = corners_px[i], corners_px[(i + 1) % 4]
        pts = EdgePoints(grey, a, b, centre)
        expected = max(8, int(np.linalg.norm(b - a) * (EDGE_SPAN[1] - EDGE_SPAN[0]) / 1.5))
        if len(pts) < max(6, EDGE_MIN_INLIERS * expected):
            return None
        norm = UndistortPoints(pts, K, dist)
        n, c, res = FitLine(norm)
        keep = np.abs(res) * f < EDGE_MAX_RESIDUAL_PX
        if keep.sum() < max(6, EDGE_MIN_INLIERS * expected):
            return None
        n, c, _ = FitLine(norm[keep])
        lines.append((n, c))
    out = []
    for i in range(4):
        p = IntersectLines(*lines[(i - 1) % 4], *lines[i])
        if p is None:
            return None
        out.append(p)
    return np.array(out)


def MarkerPose(corners: np.ndarray, side_m: float, calibration: CameraCalibration | None
               ) -> tuple[np.ndarray, np.ndarray] | None:
    """R_CM (3, 3) and p_CM (3,) [m] of the marker by solvePnP IPPE_SQUARE.

    Args:
        corners: (4, 2) corners, in pixels if ``calibration`` is given, else in
            undistorted normalised coordinates.
        side_m: The black square's side [m].
        calibration: The camera's intrinsics and distortion, or None.

    Returns:
        The pose, or None if solvePnP fails or puts the marker behind the camera.
    """
    if calibration is None:
        K, dist = np.eye(3), None
    else:
        K, dist = calibration.camera_matrix, calibration.distortion_coefficients
    ok, rvec, tvec = cv2.solvePnP(MarkerObjectPoints(side_m), corners.reshape(4, 1, 2),
                                  K, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        return None
    R, _ = cv2.Rodrigues(rvec)
    p = tvec.reshape(3)
    if not (np.all(np.isfinite(p)) and p[2] > 0):
        return None
    return R, p


def WallPlaneInCamera(R_CM: np.ndarray, p_CM: np.ndarray, thickness_m: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The wall face in C: its outward normal n_C = Mz and a point on it [m]."""
    n_C = R_CM[:, 2]
    return n_C, p_CM - thickness_m * n_C


def CameraDistance(n_C: np.ndarray, p_C: np.ndarray) -> float:
    """D_cam: the camera centre's distance from the plane (n_C, p_C) along n_C [m]."""
    return float(-n_C @ p_C)


def MeasureWallPlane(image: np.ndarray, detector, calibration: CameraCalibration,
                     marker_id: int, side_m: float, thickness_m: float,
                     refinement: str = "edges") -> tuple[np.ndarray, np.ndarray] | None:
    """The wall plane (n_C, p_C) in the camera frame from one image, or None.

    None when the marker is not seen, its edges do not fit ("edges"), the pose
    fails, or the marker does not face the camera.
    """
    grey = Grey(image)
    corners = DetectMarker(grey, detector, marker_id)
    if corners is None:
        return None
    if refinement == "edges":
        corners = RefineCornersByEdges(grey, corners, calibration)
        if corners is None:
            return None
        pose = MarkerPose(corners, side_m, None)
    else:
        pose = MarkerPose(corners, side_m, calibration)
    if pose is None:
        return None
    n_C, p_C = WallPlaneInCamera(*pose, thickness_m)
    if not n_C @ pose[1] < 0:  # Mz must point back at the camera
        return None
    return n_C, p_C


def WallOffset(n_C: np.ndarray, p_C: np.ndarray, X_WC: RigidTransform, n_W: np.ndarray,
               max_deviation_deg: float = 10.0) -> float | None:
    """c = n_W . p_W of the measured wall point, or None if the marker's normal disagrees.

    Args:
        n_C, p_C: The measured wall plane in the camera frame (WallPlaneInCamera).
        X_WC: The camera's pose when the frame was taken.
        n_W: The wall's outward unit normal in W (the scenario's).
        max_deviation_deg: The largest angle between R_WC n_C and n_W accepted.

    Returns:
        The plane's offset c [m] (points x on the wall face have n_W . x = c).
    """
    cos = float(X_WC.rotation().multiply(n_C) @ n_W)
    if cos < math.cos(math.radians(max_deviation_deg)):
        return None
    return float(n_W @ X_WC.multiply(p_C))


MAX_NORMAL_DEVIATION_DEG = 10.0

# Indices in CameraWallDistance's discrete state.
_C, _HAVE, _T_MEAS, _LOST, _GOOD = 0, 1, 2, 3, 4
_SIZE = 5


# CameraDistanceEstimator's "distance" output, in order.
_DISTANCE_OUTPUTS = (("D_wall", 1), ("D_cam", 1), ("distance_valid", 1),
                     ("measurement_age_s", 1), ("marker_lost_frames", 1))


class CameraWallDistance(Diagram):
    """D_wall from the ArUco marker seen by the tool camera, predicted between frames.

    At ``camera.rate_hz`` (periodic discrete update, plus one at
    initialization) until the contact is latched (``t_impact`` finite), the
    block reads ``camera_rgb`` (which is when the simulated camera renders),
    measures the wall point (:func:`MeasureWallPlane`) and updates the wall's
    offset c = n_W . p_W in the world frame, from the arm's measured pose at
    that instant (:func:`WallOffset`), averaged over about
    ``camera.frames_averaged`` good frames (:func:`AverageOffset`: the wall
    does not move, so averaging costs no lag in D_wall). After the contact the force loop owns
    the normal direction: no frame is read (nothing is rendered).

    Outputs, at any time (the controller samples them at 500 Hz):

    - ``D_wall`` [m]: the disc's nearest rim point's distance from the wall
      with the current measured pose, n_W . p_disc_W - c - R sin(tilt): the
      prediction between frames; NaN before the first good frame.
    - ``D_cam`` [m]: the camera centre's distance from the wall, n_W . p_C - c.
    - ``distance_valid``: 1 if the last good frame is at most
      ``camera.max_measurement_age_s`` old, else 0.
    - ``measurement_age_s`` [s]: time since the last good frame (since t = 0
      before the first one: the marker must be seen within
      ``max_measurement_age_s`` of the start).
    - ``marker_lost_frames``: frames read without a good measurement.
    - ``stop_approach``: 1 before contact while the distance is not valid and
      D_wall is not already below ``camera.lost_marker_near_wall_m`` (or is
      unknown): the trajectory pauses until the marker is seen again
      (:func:`ApproachMustStop`). Near the wall the approach goes on, on the
      predicted distance, and the transition's F/T contact force latches the
      contact if the distance is off.

    :class:`CameraDistanceEstimator` does it all: its frame update (one
    Python callback per frame) and, per control tick, one callback for the
    five distance outputs (handed out by a Selector) and one for
    ``stop_approach``, which depends on the latch (``t_impact``), which
    depends on D_wall: in the same callback as D_wall it would close an
    algebraic loop.

    .. pydrake_system::

        name: CameraWallDistance
        input_ports:
        - camera_rgb
        - p_disc_W
        - R_WT
        - t_impact
        output_ports:
        - D_wall
        - D_cam
        - distance_valid
        - measurement_age_s
        - marker_lost_frames
        - stop_approach
    """

    def __init__(self, scenario: Scenario, calibration: CameraCalibration):
        """
        Args:
            scenario: Camera (rate, extrinsic, age and near-wall limits,
                refinement), wall (normal) and marker (dictionary, id, size,
                thickness), disc radius.
            calibration: The camera's intrinsics and distortion.
        """
        super().__init__()
        builder = DiagramBuilder()
        leaf = builder.AddNamedSystem("estimator", CameraDistanceEstimator(scenario, calibration))
        self._estimator = leaf
        for name in ("camera_rgb", "p_disc_W", "R_WT", "t_impact"):
            builder.ExportInput(leaf.GetInputPort(name), name)
        for name, port in AddSelectors(builder, leaf.GetOutputPort("distance"),
                                       _DISTANCE_OUTPUTS).items():
            builder.ExportOutput(port, name)
        builder.ExportOutput(leaf.GetOutputPort("stop_approach"), "stop_approach")
        builder.BuildInto(self)

    def calibration(self) -> CameraCalibration:
        """The camera calibration in use."""
        return self._estimator.calibration()


class CameraDistanceEstimator(LeafSystem):
    """CameraWallDistance's work: the frames, the wall offset, the distances.

    Outputs: ``distance`` [D_wall, D_cam, distance_valid,
    measurement_age_s, marker_lost_frames] and ``stop_approach``.

    Discrete state (one group): [c, have_plane, t_meas, lost_frames, good_frames].

    .. pydrake_system::

        name: CameraDistanceEstimator
        input_ports:
        - camera_rgb
        - p_disc_W
        - R_WT
        - t_impact
        output_ports:
        - distance
        - stop_approach
    """

    def __init__(self, scenario: Scenario, calibration: CameraCalibration):
        super().__init__()
        from grinding.model.cell_model import WallFacePose

        c, m = scenario.camera, scenario.wall.marker
        self._calibration = calibration
        self._size = (calibration.image_width, calibration.image_height)
        self._detector = MakeDetector(m.dictionary, c.corner_refinement)
        self._refinement = c.corner_refinement
        self._marker = (m.id, m.side_m, m.thickness_m)
        self._n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2].copy()
        self._X_TC = CameraPose_TC(c)
        self._R = scenario.tool.disc_diameter_m / 2.0
        self._max_age = c.max_measurement_age_s
        self._near_wall = c.lost_marker_near_wall_m
        self._frames_averaged = c.frames_averaged
        self._image = self.DeclareAbstractInputPort("camera_rgb", _Value(ImageRgba8U(*self._size)))
        self._p = self.DeclareVectorInputPort("p_disc_W", 3)
        self._R_WT = self.DeclareVectorInputPort("R_WT", 9)
        self._t_impact = self.DeclareVectorInputPort("t_impact", 1)
        # t_meas starts at t = 0: the marker must be seen within
        # max_measurement_age_s of the start (a supervisor that looks at the
        # initialization instant, before the first frame, sees a valid distance).
        x0 = np.zeros(_SIZE)
        self._state = self.DeclareDiscreteState(x0)
        update = Timed(self, self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / c.rate_hz, 0.0, update)
        self.DeclareInitializationDiscreteUpdateEvent(update)

        xd, time = self.xd_ticket(), self.time_ticket()
        pose = {xd, self._p.ticket(), self._R_WT.ticket()}
        self.DeclareVectorOutputPort("distance", len(_DISTANCE_OUTPUTS),
                                     Timed(self, self._CalcDistance),
                                     prerequisites_of_calc=pose | {time})
        self.DeclareVectorOutputPort(
            "stop_approach", 1, Timed(self, self._CalcStop),
            prerequisites_of_calc=pose | {time, self._t_impact.ticket()})

    def calibration(self) -> CameraCalibration:
        """The camera calibration in use."""
        return self._calibration

    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()

    def _X_WT(self, context) -> RigidTransform:
        R_WT = RotationMatrix(self._R_WT.Eval(context).reshape(3, 3))
        return RigidTransform(R_WT, self._p.Eval(context))

    def _update(self, context, discrete_state) -> None:
        if math.isfinite(float(self._t_impact.Eval(context)[0])):
            return  # in contact: the camera is not needed
        x = self._x(context).copy()
        image = self._image.Eval(context)
        offset = None
        if (image.width(), image.height()) == self._size:
            marker_id, side, thickness = self._marker
            plane = MeasureWallPlane(np.asarray(image.data), self._detector,
                                     self._calibration, marker_id, side, thickness,
                                     self._refinement)
            if plane is not None:
                offset = WallOffset(*plane, self._X_WT(context) @ self._X_TC, self._n_W,
                                    MAX_NORMAL_DEVIATION_DEG)
        if offset is None:
            x[_LOST] += 1.0
        else:
            x[_C] = AverageOffset(x[_C], offset, int(x[_GOOD]), self._frames_averaged)
            x[_HAVE] = 1.0
            x[_T_MEAS] = context.get_time()
            x[_GOOD] += 1.0
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _distances(self, context) -> tuple[float, float]:
        x = self._x(context)
        if x[_HAVE] < 0.5:
            return math.nan, math.nan
        X_WT = self._X_WT(context)
        n_W, c = self._n_W, x[_C]
        D_wall = DiscWallDistance(X_WT.translation(), X_WT.rotation().matrix()[:, 2], self._R,
                                  c * n_W, n_W)
        D_cam = float(n_W @ (X_WT @ self._X_TC).translation() - c)
        return D_wall, D_cam

    def _age(self, context) -> float:
        return context.get_time() - self._x(context)[_T_MEAS]

    def _CalcDistance(self, context, output: BasicVector) -> None:
        D_wall, D_cam = self._distances(context)
        age = self._age(context)
        output.get_mutable_value()[:] = (D_wall, D_cam, float(age <= self._max_age), age,
                                         self._x(context)[_LOST])

    def _CalcStop(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(ApproachMustStop(
            float(self._t_impact.Eval(context)[0]), self._age(context) <= self._max_age,
            self._distances(context)[0], self._near_wall)))


def ApproachMustStop(t_impact: float, valid: bool, D_wall: float, near_wall_m: float) -> bool:
    """Whether a lost marker stops the approach.

    Before contact (t_impact infinite), with no valid distance, unless the
    predicted D_wall is already below ``near_wall_m`` (then the approach goes
    on and the F/T contact force latches the contact). An unknown D_wall (NaN:
    the marker was never seen) stops it.
    """
    if math.isfinite(t_impact) or valid:
        return False
    return not (math.isfinite(D_wall) and D_wall < near_wall_m)


def _Value(example):
    from pydrake.common.value import Value

    return Value(example)
