"""Camera distance: render and detection cost per frame, and the precision they buy.

For each camera setting, frames of the approach (D_wall from D_initial down to
contact, at two tool tilts) are rendered with grinding.cell.camera_sim.CameraRig at
the scenario's realistic settings (lighting, lens, blur, noise), and D_wall is
measured as the controller does. Printed per setting: the render time, the
optics post-process (pixel area, lens, blur, noise), the detection (ArUco +
refinement + solvePnP), and the D_wall error RMS / max against the truth, with
the wall's normal (what the controller uses) and with the marker's own
measured normal (why it does not).

    python3 benchmarks/camera_cost.py [--frames N] [--quick]
    python3 benchmarks/camera_cost.py --smoke     # one setting, two frames (the CI's check)

Timings are medians on this machine (2 shared cores, software EGL rendering).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from grinding.cell.camera_sim import CameraRig, ToolPoseOnWall
from grinding.config import LoadScenario
from grinding.model.cell_model import DiscWallDistance
from grinding.perception.camera_distance import CameraPose_TC, MakeDetector, MeasureWallPlane

TILTS = ((0.0, 0.0), (2.0, -1.5))
# (label, scenario overrides, corner refinement)
SETTINGS = (
    ("320x240", ["camera.width=320", "camera.height=240"], "none"),
    ("320x240", ["camera.width=320", "camera.height=240"], "subpix"),
    ("320x240", ["camera.width=320", "camera.height=240"], "edges"),
    ("640x480", [], "none"),
    ("640x480", [], "subpix"),
    ("640x480 (default)", [], "edges"),
    ("640x480 ss2", ["camera.supersampling=2"], "edges"),
    ("640x480 headlight, ideal", ["camera.lighting=headlight", "camera.image_noise_std=0",
                                  "camera.blur_sigma_px=0",
                                  "camera.distortion_coefficients=[0,0,0,0,0]"], "edges"),
    ("1280x960", ["camera.width=1280", "camera.height=960"], "subpix"),
    ("1280x960", ["camera.width=1280", "camera.height=960"], "edges"),
)


def Measure(overrides: list[str], refinement: str, n_frames: int) -> dict:
    """Costs [ms] and D_wall errors [mm] of one setting over the approach."""
    s = LoadScenario(name="Short", overrides=["camera.enabled=true", *overrides])
    rig = CameraRig(s)
    m = s.wall.marker
    detector = MakeDetector(m.dictionary, refinement)
    X_TC = CameraPose_TC(s.camera)
    R = s.tool.disc_diameter_m / 2
    rig.Image(ToolPoseOnWall(s, 0.04))  # the renderer's first frame is slow
    render, optics, detect, e_wall, e_own, lost = [], [], [], [], [], 0
    for k, D in enumerate(np.linspace(s.transition.D_initial_m, 0.0, n_frames)):
        for tilt in TILTS:
            X_PT = ToolPoseOnWall(s, D, tilt)
            t0 = time.perf_counter()
            ideal = rig.Render(X_PT)[..., :3]
            t1 = time.perf_counter()
            image = rig.optics.Degrade(ideal, k / s.camera.rate_hz)
            t2 = time.perf_counter()
            plane = MeasureWallPlane(image, detector, rig.calibration, m.id, m.side_m,
                                     m.thickness_m, refinement)
            t3 = time.perf_counter()
            render.append(t1 - t0)
            optics.append(t2 - t1)
            detect.append(t3 - t2)
            if plane is None:
                lost += 1
                continue
            X_PC = X_PT @ X_TC
            p_P, n_P = X_PC.multiply(plane[1]), X_PC.rotation().multiply(plane[0])
            axis = X_PT.rotation().matrix()[:, 2]
            e_wall.append(DiscWallDistance(X_PT.translation(), axis, R, p_P, [0, 0, 1.0]) - D)
            e_own.append(DiscWallDistance(X_PT.translation(), axis, R, p_P, n_P) - D)

    def stats(e):
        e = 1000 * np.asarray(e)
        return (float(np.sqrt(np.mean(e**2))), float(np.abs(e).max())) if e.size else (
            np.nan, np.nan)

    return {"render_ms": 1000 * np.median(render), "optics_ms": 1000 * np.median(optics),
            "detect_ms": 1000 * np.median(detect), "wall": stats(e_wall), "own": stats(e_own),
            "lost": lost, "frames": len(render)}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=21, help="distances per tilt (default 21)")
    p.add_argument("--quick", action="store_true", help="640x480 settings only")
    p.add_argument("--smoke", action="store_true",
                   help="the first setting, two frames: the CI's check that the script runs")
    args = p.parse_args(argv)
    settings = [x for x in SETTINGS if not args.quick or x[0].startswith("640")]
    if args.smoke:
        settings, args.frames = settings[:1], 2
    print(f"{'setting':28s} {'refine':7s} {'render':>8s} {'optics':>7s} {'detect':>7s} "
          f"{'D_wall rms/max [mm]':>20s} {'own normal rms/max':>19s} {'lost':>7s}")
    for label, overrides, refinement in settings:
        r = Measure(overrides, refinement, args.frames)
        print(f"{label:28s} {refinement:7s} {r['render_ms']:6.1f}ms {r['optics_ms']:5.1f}ms "
              f"{r['detect_ms']:5.1f}ms {r['wall'][0]:9.3f} / {r['wall'][1]:6.3f}  "
              f"{r['own'][0]:8.3f} / {r['own'][1]:6.3f} {r['lost']:3d}/{r['frames']}",
              flush=True)


if __name__ == "__main__":
    main()
