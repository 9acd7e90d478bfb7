"""The simulated camera's imperfections: lighting, pixel area, lens, blur and noise.

Drake's RgbdSensor draws an ideal pinhole image: every pixel samples the scene
at its centre (hard, aliased edges), no lens distortion, no noise, and by
default a headlight that lights every surface evenly. A real camera is none of
that, and an ArUco distance measured on ideal images would be optimistic. The
station therefore renders at ``camera.supersampling`` times the size and
passes the render through :class:`SimulatedCameraOptics`:

1. pixel area: N x N render pixels are averaged into one sensor pixel
   (:func:`AveragePixels`);
2. lens: radial/tangential distortion with ``camera.distortion_coefficients``
   around the renderer's principal point (:func:`LensDistortionMaps`, applied
   with ``cv2.remap``), so the calibration file really matters;
3. optics blur: a Gaussian of ``camera.blur_sigma_px``;
4. sensor noise: white Gaussian noise of ``camera.image_noise_std`` grey
   levels per channel, seeded by ``camera.noise_seed`` and the frame's time
   (reproducible, no hidden state), then quantised to 8 bits.

Lighting (:func:`RenderParams`): "workshop" is an off-axis spot lamp above the
robot plus a dim ring light on the camera, so the wall and the marker are lit
unevenly (a gradient across the marker, a darker background); "headlight" is
Drake's default. No shadows: VTK's shadow maps drew acne around the marker's
thin plate (false dark dots along its edges) and tripled the render time.
"""

from __future__ import annotations

import cv2
import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import LightParameter, RenderEngineVtkParams, Rgba
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from grinding.config import CameraSpec, PathWaypoints
from grinding.perception.camera_calibration import (
    CameraCalibration,
    SimulatedCameraCalibration,
    UndistortPoints,
)


def RenderParams(camera: CameraSpec) -> RenderEngineVtkParams:
    """RenderEngineVtk parameters for the scenario's lighting."""
    if camera.lighting == "headlight":
        return RenderEngineVtkParams()
    lights = [
        # A work lamp above and beside the robot, aimed at the wall (world frame).
        LightParameter(type="spot", frame="world", position=[0.2, 0.6, 1.6],
                       direction=[0.7, -0.55, -1.0], cone_angle=45.0, intensity=1.0,
                       color=Rgba(1.0, 0.96, 0.9, 1.0)),
        # The camera's dim ring light.
        LightParameter(type="directional", frame="camera", intensity=0.3),
    ]
    return RenderEngineVtkParams(lights=lights,
                                 default_clear_color=[0.35, 0.35, 0.38])


def AveragePixels(image: np.ndarray, n: int) -> np.ndarray:
    """Averages n x n pixel blocks (the sensor's pixel area), rounded to the image's type."""
    if n == 1:
        return image
    h, w = image.shape[0] // n, image.shape[1] // n
    return cv2.resize(image[: h * n, : w * n], (w, h), interpolation=cv2.INTER_AREA)


def LensDistortionMaps(calibration: CameraCalibration) -> tuple[np.ndarray, np.ndarray]:
    """cv2.remap maps that distort an ideal pinhole image with the calibration's lens.

    For each pixel u_d of the distorted image, the ideal image's pixel that the
    lens brings there: K undistort(K^-1 u_d), the inverse of OpenCV's model
    (so cv2.projectPoints with the same K and coefficients predicts where a
    point appears in the distorted image).

    Returns:
        (map_x, map_y), float32 (height, width).
    """
    K, dist = calibration.camera_matrix, calibration.distortion_coefficients
    w, h = calibration.image_width, calibration.image_height
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    ideal = UndistortPoints(pts, K, dist, P=K).reshape(h, w, 2)
    return ideal[..., 0].astype(np.float32), ideal[..., 1].astype(np.float32)


def DegradeImage(rgb: np.ndarray, supersampling: int, maps, blur_sigma_px: float,
                 noise_std: float, seed: int) -> np.ndarray:
    """An ideal render (ss*h, ss*w, 3) as the camera delivers it: (h, w, 3) uint8.

    Pixel area, lens and blur work on 8-bit images (OpenCV's fixed-point
    paths, several times cheaper than float): each rounds to a grey level,
    an error of std 0.3 levels, well under the sensor noise (3 levels by
    default). The noise is added in float and the sum saturated and rounded
    to 8 bits once.

    Args:
        rgb: The render, uint8.
        supersampling: Its scale factor N.
        maps: From :func:`LensDistortionMaps`, or None for no distortion.
        blur_sigma_px: Optics blur [px of the delivered image], 0 for none.
        noise_std: Sensor noise std [grey levels], 0 for none.
        seed: The frame's noise seed (OpenCV's generator, reseeded here, so the
            same seed gives the same noise).
    """
    image = AveragePixels(rgb, supersampling)
    if maps is not None:
        image = cv2.remap(image, maps[0], maps[1], cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)
    if blur_sigma_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), blur_sigma_px)
    if noise_std > 0:
        noise = np.empty(image.shape, np.float32)
        cv2.setRNGSeed(int(seed))
        cv2.randn(noise.reshape(image.shape[0], -1), 0.0, float(noise_std))
        image = cv2.add(image, noise, dtype=cv2.CV_8U)  # saturated, rounded
    return image.copy() if image is rgb else image  # never the caller's array


class SimulatedCameraOptics(LeafSystem):
    """The simulated camera's pixel area, lens, blur and noise on a Drake render.

    The output is computed when read (a cache entry on the render and the
    time), so nothing is rendered or degraded unless a consumer samples the
    camera. The noise of the image read at time t is drawn from a generator
    seeded by (noise_seed, round(t * rate_hz)): the same frame time always
    gives the same image.

    .. pydrake_system::

        name: SimulatedCameraOptics
        input_ports:
        - render_rgba
        output_ports:
        - rgba
    """

    def __init__(self, camera: CameraSpec):
        """
        Args:
            camera: The scenario's camera (size, supersampling, lens, blur, noise).
        """
        super().__init__()
        self._camera = camera
        self._calibration = SimulatedCameraCalibration(camera)
        distorted = np.any(np.asarray(camera.distortion_coefficients) != 0)
        self._maps = LensDistortionMaps(self._calibration) if distorted else None
        self._render = self.DeclareAbstractInputPort(
            "render_rgba", Value(ImageRgba8U(camera.width * camera.supersampling,
                                             camera.height * camera.supersampling)))
        self.DeclareAbstractOutputPort(
            "rgba", lambda: Value(ImageRgba8U(camera.width, camera.height)), self._calc,
            prerequisites_of_calc={self._render.ticket(), self.time_ticket()})

    def calibration(self) -> CameraCalibration:
        """The calibration of the images this block delivers."""
        return self._calibration

    def Degrade(self, render_rgb: np.ndarray, t: float) -> np.ndarray:
        """The delivered image (h, w, 3) of a render (ss*h, ss*w, 3) read at time t."""
        c = self._camera
        frame = int(round(t * c.rate_hz))
        seed = (int(c.noise_seed) * 1_000_003 + frame) % (2**31 - 1)
        return DegradeImage(render_rgb, c.supersampling, self._maps, c.blur_sigma_px,
                            c.image_noise_std, seed)

    def _calc(self, context, output) -> None:
        render = self._render.Eval(context)
        rgb = self.Degrade(cv2.cvtColor(np.asarray(render.data), cv2.COLOR_RGBA2RGB),
                           context.get_time())
        output.get_mutable_value().mutable_data[:] = cv2.cvtColor(rgb, cv2.COLOR_RGB2RGBA)


def AddCamera(builder, scene_graph, camera: CameraSpec, parent_frame_id, X_PC
              ) -> SimulatedCameraOptics:
    """Adds the simulated camera: a VTK renderer, an RgbdSensor and its optics.

    The RgbdSensor (not RgbdSensorDiscrete) renders only when its image is
    read, i.e. when a consumer samples the optics' output, at
    ``camera.supersampling`` times the image size.

    Args:
        builder: The DiagramBuilder.
        scene_graph: The SceneGraph whose geometry the camera sees.
        camera: The scenario's camera.
        parent_frame_id: The geometry FrameId the camera is mounted on.
        X_PC: The camera's pose C in that frame (Drake's camera convention:
            Cz forward, Cx right, Cy down).

    Returns:
        The optics block; its "rgba" output is the camera's image.
    """
    from pydrake.geometry import (
        ClippingRange,
        ColorRenderCamera,
        DepthRange,
        DepthRenderCamera,
        MakeRenderEngineVtk,
        RenderCameraCore,
    )
    from pydrake.systems.sensors import CameraInfo, RgbdSensor

    renderer = "camera_vtk"
    scene_graph.AddRenderer(renderer, MakeRenderEngineVtk(RenderParams(camera)))
    n = camera.supersampling
    info = CameraInfo(camera.width * n, camera.height * n, np.radians(camera.fov_y_deg))
    core = RenderCameraCore(renderer, info, ClippingRange(0.01, 5.0), RigidTransform())
    sensor = builder.AddNamedSystem("camera", RgbdSensor(
        parent_frame_id, X_PC, ColorRenderCamera(core, False),
        DepthRenderCamera(core, DepthRange(0.02, 4.5))))
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    optics = builder.AddNamedSystem("camera_optics", SimulatedCameraOptics(camera))
    builder.Connect(sensor.color_image_output_port(), optics.GetInputPort("render_rgba"))
    return optics


class CameraRig:
    """A camera-only scene for tests and benchmarks: the wall, its marker, the tool.

    The tool (disc and spindle visuals, camera at X_TC) is a free body whose
    pose is set directly, so frames at chosen distances and tilts are
    rendered without simulating the arm. The camera is the station's
    (:func:`AddCamera`), with the same lighting, optics and noise.
    """

    def __init__(self, scenario, occluder_P: tuple | None = None):
        """
        Args:
            scenario: The scenario (wall, marker, tool, camera).
            occluder_P: Optional (center (3,), size (3,)) [m] of a dark box in
                the wall frame P, e.g. to cover part of the marker.
        """
        from pydrake.geometry import Box, Cylinder
        from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
        from pydrake.multibody.tree import SpatialInertia
        from pydrake.systems.framework import DiagramBuilder

        from grinding.model.cell_model import AddWall
        from grinding.perception.camera_distance import CameraPose_TC

        self.scenario = scenario
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
        self.X_WP = AddWall(plant, scenario)
        tool = scenario.tool
        body = plant.AddRigidBody("tool", SpatialInertia.SolidSphereWithMass(1.0, 0.05))
        plant.RegisterVisualGeometry(
            body, RigidTransform([0, 0, -tool.disc_thickness_m / 2]),
            Cylinder(tool.disc_diameter_m / 2, tool.disc_thickness_m), "disc",
            np.array([0.55, 0.35, 0.2, 1.0]))
        spindle_len = tool.tool_length_m - tool.disc_thickness_m
        plant.RegisterVisualGeometry(
            body, RigidTransform([0, 0, -tool.disc_thickness_m - spindle_len / 2]),
            Cylinder(tool.spindle_radius_m, spindle_len), "spindle",
            np.array([0.3, 0.3, 0.32, 1.0]))
        if occluder_P is not None:
            centre, size = occluder_P
            plant.RegisterVisualGeometry(
                plant.world_body(), self.X_WP @ RigidTransform(np.asarray(centre, float)),
                Box(*size), "occluder", np.array([0.1, 0.1, 0.1, 1.0]))
        plant.Finalize()
        self._plant, self._body = plant, body
        optics = AddCamera(builder, scene_graph, scenario.camera,
                           plant.GetBodyFrameIdOrThrow(body.index()),
                           CameraPose_TC(scenario.camera))
        builder.ExportOutput(optics.GetOutputPort("rgba"), "camera_rgb")
        self.diagram = builder.Build()
        self.optics = optics
        self.calibration = optics.calibration()
        self.context = self.diagram.CreateDefaultContext()
        self._plant_context = plant.GetMyMutableContextFromRoot(self.context)

    def SetToolPose(self, X_PT: RigidTransform) -> None:
        """Puts the disc face frame T at X_PT in the wall frame P."""
        self._plant.SetFreeBodyPose(self._plant_context, self._body, self.X_WP @ X_PT)

    def Image(self, X_PT: RigidTransform, t: float = 0.0) -> np.ndarray:
        """The camera's RGBA image (h, w, 4) with the tool at X_PT, at time t (noise)."""
        self.SetToolPose(X_PT)
        self.context.SetTime(t)
        return np.array(self.diagram.GetOutputPort("camera_rgb").Eval(self.context).data)

    def Render(self, X_PT: RigidTransform) -> np.ndarray:
        """The ideal (supersampled) render alone, for cost measurements."""
        self.SetToolPose(X_PT)
        sensor = self.diagram.GetSubsystemByName("camera")
        return np.array(sensor.color_image_output_port().Eval(
            sensor.GetMyContextFromRoot(self.context)).data)


def ToolPoseOnWall(scenario, D_m: float, tilt_deg: tuple[float, float] = (0.0, 0.0),
                   p_P: tuple[float, float] | None = None) -> RigidTransform:
    """X_PT: the disc facing the wall (Tz = -Pz, Ty = -Py), tilted, its rim D_m away.

    Args:
        scenario: For the first waypoint (the default position) and the disc.
        D_m: The nearest rim point's distance from the wall face [m].
        tilt_deg: Rotations of the tool about its Tx then Ty axes [deg].
        p_P: (x, y) of the disc centre on the wall [m]; default the first waypoint.
    """
    from pydrake.math import RollPitchYaw, RotationMatrix

    x, y = PathWaypoints(scenario.task)[0] if p_P is None else p_P
    R_PT = RotationMatrix(np.diag([1.0, -1.0, -1.0])) @ RotationMatrix(
        RollPitchYaw(np.radians(tilt_deg[0]), np.radians(tilt_deg[1]), 0.0))
    axis = R_PT.matrix()[:, 2]
    R = scenario.tool.disc_diameter_m / 2
    z = D_m + R * np.sqrt(max(0.0, 1.0 - axis[2] ** 2))
    return RigidTransform(R_PT, [x, y, z])
