"""Meshcat for the grinding cell: a server on localhost, the camera on the disc, the replay.

``MakeGrindingStation`` (given a Meshcat) adds Drake's MeshcatVisualizer and
ContactVisualizer (the contact force as an arrow) and aims the camera with
:func:`AimCamera`; the run records with :func:`StartReplayRecording` and
writes ``replay.html`` with :func:`SaveReplay`.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams

from grinding.config import PathWaypoints, Scenario
from grinding.config.outputs import WriteText
from grinding.model.cell_model import WallFacePose

# Where the camera looks from, in the wall's frame, relative to the disc's first
# waypoint on the wall face: in front of the wall (along its normal), to the side
# along the wall and above, so the gap between the disc and the wall shows until
# the contact; about 1 m away, so the wrist and the tool fill the view.
CAMERA_OFFSET_NORMAL_M = 0.45
CAMERA_OFFSET_LATERAL_M = 0.75
CAMERA_OFFSET_UP_M = 0.26


def LocalMeshcat() -> Meshcat:
    """A Meshcat server on localhost (the first free port from 7000), made silently.

    Drake's "Meshcat listening for connections" line is not logged: a caller
    that shows the view says where (``web_url()``); a run that only writes its
    replay says nothing.
    """
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(max(level, logging.WARNING))
    try:
        return Meshcat(MeshcatParams(host="localhost"))
    finally:
        logger.setLevel(level)


def CameraPose(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(p_WC, p_WT): the camera's position and its target, the first waypoint on the wall.

    The camera is offset from the target along the wall normal (toward the
    robot), along the wall's horizontal (to the side) and up (world z).
    """
    X_WP = WallFacePose(scenario.wall)
    x, y = PathWaypoints(scenario.task)[0]
    target = X_WP.multiply([x, y, 0.0])
    n_W = X_WP.rotation().matrix()[:, 2]
    up = np.array([0.0, 0.0, 1.0])
    side = np.cross(up, n_W)
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-9 else np.array([0, 1.0, 0])
    camera = (target + CAMERA_OFFSET_NORMAL_M * n_W + CAMERA_OFFSET_LATERAL_M * side
              + CAMERA_OFFSET_UP_M * up)
    return camera, target


def AimCamera(meshcat: Meshcat, scenario: Scenario) -> None:
    """Points Meshcat's default camera at the disc's first waypoint (:func:`CameraPose`).

    The pose is part of the scene, so a browser that connects later and the
    saved replay (``StaticHtml``) open on it too.
    """
    meshcat.SetCameraPose(*CameraPose(scenario))


def StartReplayRecording(meshcat: Meshcat, live: bool) -> None:
    """Starts recording the replay; ``live``: keep updating the live view while recording.

    Without live updates (a Meshcat made only for the replay, nobody watching)
    each frame is only recorded, and a browser would see the bodies where
    they were first drawn (the world origin).
    """
    meshcat.StartRecording(set_visualizations_while_recording=live)


def SaveReplay(meshcat: Meshcat, path: Path | None) -> None:
    """Stops the recording, publishes it to the live view and writes it to ``path``.

    The file (``replay.html``) is the scene and its animation in one HTML page
    that opens offline, written atomically (grinding.config.outputs); None only
    publishes.
    """
    meshcat.StopRecording()
    meshcat.PublishRecording()
    if path is not None:
        WriteText(path, meshcat.StaticHtml())
