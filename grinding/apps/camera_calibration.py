"""``python -m grinding.apps.camera_calibration OUT.yaml``: the simulated camera's calibration."""

import sys
from pathlib import Path

from grinding.apps.common import OneLineParser
from grinding.config import ScenarioError
from grinding.perception.camera_calibration import SimulatedCameraCalibration, WriteCalibration


def main(argv=None) -> int:
    """``python -m grinding.apps.camera_calibration OUT.yaml``: the simulated camera's file."""
    from grinding.config import LoadScenario

    p = OneLineParser(prog="python -m grinding.apps.camera_calibration",
                      description="Write the simulated camera's calibration in OpenCV's format.",
                      epilog=(
                          "examples:\n"
                          "  python -m grinding.apps.camera_calibration runs/calibration.yaml\n"
                          "  python -m grinding.apps.camera_calibration cam.xml "
                          "--set camera.width=1280 --set camera.height=960\n\n"
                          "exit codes:\n  0    written\n  2    bad input (one line on stderr)"))
    p.add_argument("out", type=Path, metavar="FILE", help="file to write (.yaml, .yml or .xml)")
    p.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                   help="scenario YAML file (default: the project's)")
    p.add_argument("--scenario-name", default=None, metavar="NAME",
                   help="which scenario (default: Paper, or the file's only one)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="dotted.path=value", help="override a scenario field (repeatable)")
    args = p.parse_args(argv)
    try:
        scenario = LoadScenario(args.scenario, name=args.scenario_name,
                                overrides=args.overrides)
        print(WriteCalibration(args.out, SimulatedCameraCalibration(scenario.camera)))
    except ScenarioError as e:
        print(f"{p.prog}: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
