"""``python -m grinding.apps.marker_texture``: the default ArUco marker texture, into models/."""


import cv2

from grinding.config import MarkerConfig, ResolveModelPath
from grinding.config.outputs import AtomicPath
from grinding.model.aruco_marker import MakeMarkerImage


def main() -> None:
    """Writes the default marker texture into models/ (this module's ``python -m``)."""
    marker = MarkerConfig()
    path = ResolveModelPath(marker.texture_file)
    path.parent.mkdir(parents=True, exist_ok=True)
    with AtomicPath(path) as tmp:  # the temporary keeps the .png that imwrite reads
        if not cv2.imwrite(str(tmp), MakeMarkerImage(marker)):
            raise OSError(f"cannot write {path}")
    print(path)


if __name__ == "__main__":
    main()
