"""``python -m grinding.apps.marker_texture``: the default ArUco marker texture, into models/."""

import sys

import cv2

from grinding.apps.common import OneLineParser
from grinding.config import MarkerConfig, ResolveModelPath
from grinding.config.outputs import AtomicPath
from grinding.model.aruco_marker import MakeMarkerImage

EPILOG = """The marker (its dictionary, id and margin) is the scenario's default
MarkerConfig; the file is the one the scenarios' wall.marker.texture_file names.

examples:
  python -m grinding.apps.marker_texture   # rewrites models/textures/aruco_4x4_50_id7.png

exit codes:
  0    written (its path is printed)
  1    the file could not be written"""


def main(argv=None) -> int:
    """Writes the default marker texture into models/ (this module's ``python -m``)."""
    OneLineParser(prog="python -m grinding.apps.marker_texture", epilog=EPILOG, description=(
        "Write the default ArUco marker texture (the one the simulated wall carries)\n"
        "into models/.")).parse_args(argv)
    marker = MarkerConfig()
    path = ResolveModelPath(marker.texture_file)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with AtomicPath(path) as tmp:  # the temporary keeps the .png that imwrite reads
            if not cv2.imwrite(str(tmp), MakeMarkerImage(marker)):
                raise OSError("OpenCV wrote nothing")  # AtomicPath leaves the old file
    except OSError as e:
        print(f"python -m grinding.apps.marker_texture: error: cannot write {path} ({e})",
              file=sys.stderr)
        return 1
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
