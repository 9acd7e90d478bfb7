"""``grinding-sim``: run a grinding scenario headless and write its results."""

import argparse
import math
import sys
import time
from pathlib import Path

from grinding.scenario import DEFAULT_SCENARIO_NAME, ScenarioError, load_scenario

SUMMARY = (
    ("first_contact_time_s", "first contact", "s"), ("impact_time_s", "impact latched", "s"),
    ("impact_overshoot_N", "impact overshoot", "N"),
    ("contact_force_max_N", "max contact force", "N"),
    ("force_error_rms_N", "force error rms", "N"), ("force_error_max_N", "force error max", "N"),
    ("path_error_rms_mm", "path error rms", "mm"), ("path_error_max_mm", "path error max", "mm"),
    ("free_space_error_max_mm", "free-space error max", "mm"),
    ("wrist_torque_max_Nm", "wrist torque max (J5, J6)", "N.m"),
    ("zmp_inside_fraction", "ZMP inside the disc", ""),
    ("realtime_factor", "realtime factor", "x"),
)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="grinding-sim", description=__doc__)
    p.add_argument("--scenario", type=Path, default=None,
                   help="scenario YAML file (default: models/scenarios/grinding.scenarios.yaml)")
    p.add_argument("--scenario-name", default=DEFAULT_SCENARIO_NAME,
                   help="which scenario of the file (default: %(default)s)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="dotted.path=value", help="override a scenario field (repeatable)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: a new folder under runs/)")
    p.add_argument("--controller", choices=["smooth"], default="smooth",
                   help="contact strategy (default: %(default)s, the paper's)")
    p.add_argument("--distance", choices=["geometric"], default="geometric",
                   help="source of D_wall (default: %(default)s)")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time [s] (default: the whole path)")
    p.add_argument("--meshcat", action="store_true", help="show the run live in Meshcat")
    p.add_argument("--no-replay", action="store_true", help="do not write replay.html")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv=None) -> int:
    """Entry point of ``grinding-sim`` and ``python -m grinding``."""
    args = _parser().parse_args(argv)
    try:
        overrides = list(args.overrides)
        if args.distance == "geometric":
            overrides.insert(0, "camera.enabled=false")  # nothing needs images
        scenario = load_scenario(args.scenario, args.scenario_name, overrides)
        from grinding.kinematics import CheckPathReachable

        CheckPathReachable(scenario)
        if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
            raise ScenarioError(f"--duration must be > 0, got {args.duration}")
    except ScenarioError as e:
        print(f"grinding-sim: error: {e}", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / time.strftime("%Y%m%d-%H%M%S")
    from pydrake.geometry import Meshcat

    from diagrams.grinding_run import RunScenario

    meshcat = Meshcat() if args.meshcat else None
    if meshcat is not None:
        print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr)
    try:
        metrics, _ = RunScenario(scenario, out, meshcat=meshcat, replay=not args.no_replay,
                                 progress=not args.quiet, duration_s=args.duration)
    except ScenarioError as e:
        print(f"grinding-sim: error: {e}", file=sys.stderr)
        return 2
    print(f"scenario {args.scenario_name}: completed={metrics['completed']}")
    for key, label, unit in SUMMARY:
        value = metrics.get(key, math.nan)
        print(f"  {label:28s} {value:10.3f} {unit}")
    print(f"wrote {out}/ (metrics.json, log.npz, fig03..fig11, replay.html)")
    return 0 if metrics["completed"] else 1


if __name__ == "__main__":
    sys.exit(main())
