"""The wall distance from the tool camera and the ArUco marker, against the truth.

What it shows: the paper measures the disc-to-wall distance D_wall with a
camera that sees an ArUco marker on the wall (Section 2.2). With
``distance="camera"``, ``BuildClosedLoop`` wires the simulated cell's
``camera_rgb`` (a ``RgbdSensor`` rendered by VTK, with lighting, lens
distortion, blur and noise: ``grinding.cell.camera_sim``) to the
controller's ``CameraWallDistance`` block
(``grinding.perception.camera_distance``: ``cv2.aruco`` detection, corners
refined on the edges, ``solvePnP``, the wall plane in the world frame,
predicted between the 30 Hz frames from the arm's measured pose), whose
D_wall drives the transition (Eq. 9-12) instead of the geometric distance.

It prints, every ``--every`` seconds of the approach, the camera's D_wall
and D_cam (the camera centre's distance), whether the measurement is valid,
the frames without a good marker, and the true D_wall (the disc's nearest rim
point from the real wall, ``DiscWallDistance`` on the station's ground-truth
disc pose), then the error's RMS and maximum. The camera needs
``camera.enabled: true`` (the scenarios' default).

Run::

    .venv/bin/python examples/camera_distance.py [--duration 3] [--every 0.25]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from pydrake.systems.analysis import Simulator

from grinding import BuildClosedLoop, LoadScenario
from grinding.diagrams.station import InitializeContext
from grinding.model.cell_model import DiscWallDistance, RealWallPose


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario-name", default="Short")
    parser.add_argument("--duration", type=float, default=3.0, help="simulated time [s]")
    parser.add_argument("--every", type=float, default=0.25, help="print period [s]")
    args = parser.parse_args(argv)

    scenario = LoadScenario(name=args.scenario_name, overrides=["camera.enabled=true"])
    loop = BuildClosedLoop(scenario, distance="camera")
    simulator = Simulator(loop.diagram)
    root = simulator.get_mutable_context()
    InitializeContext(loop.diagram, root, scenario)
    simulator.Initialize()
    station = loop.station.GetMyContextFromRoot(root)
    controller = loop.controller.GetMyContextFromRoot(root)
    X_WP = RealWallPose(scenario)
    p_WP, n_W = X_WP.translation(), X_WP.rotation().matrix()[:, 2]
    radius = scenario.tool.disc_diameter_m / 2

    def Out(system, context, name):
        return system.GetOutputPort(name).Eval(context)

    errors = []
    print(f"{'t_s':>6} {'D_wall_cam_mm':>14} {'D_cam_mm':>9} {'valid':>5} {'lost':>4} "
          f"{'D_wall_true_mm':>15} {'error_mm':>9}")
    for t in np.arange(args.every, args.duration + 1e-9, args.every):
        simulator.AdvanceTo(float(t))
        D_wall = Out(loop.controller, controller, "D_wall")[0]
        D_cam = Out(loop.controller, controller, "D_cam")[0]
        valid = int(Out(loop.controller, controller, "distance_valid")[0])
        lost = int(Out(loop.controller, controller, "marker_lost_frames")[0])
        axis = Out(loop.station, station, "true_tool_axis_W")
        true = DiscWallDistance(Out(loop.station, station, "true_disc_position_W"),
                                axis / np.linalg.norm(axis), radius, p_WP, n_W)
        error = (D_wall - true) * 1000.0
        if valid:
            errors.append(error)
        print(f"{t:6.2f} {D_wall * 1000:14.3f} {D_cam * 1000:9.3f} {valid:5d} {lost:4d} "
              f"{true * 1000:15.3f} {error:9.3f}")
    if errors:
        errors = np.array(errors)
        print(f"camera D_wall error over {errors.size} valid samples: RMS "
              f"{np.sqrt(np.mean(errors**2)):.3f} mm, max {np.max(np.abs(errors)):.3f} mm")
    else:
        print("no valid camera measurement in the run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
