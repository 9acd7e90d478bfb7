"""The ArUco marker texture on the wall: generated, checked and located."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from grinding.config import MarkerConfig, ResolveModelPath, ScenarioError

TEXTURE_PX = 512


def ArucoDictionary(name: str):
    """The OpenCV predefined dictionary called ``name`` (e.g. "DICT_4X4_50")."""
    code = getattr(cv2.aruco, name, None) if name.startswith("DICT_") else None
    if not isinstance(code, int):
        raise ScenarioError(
            f"scenario field 'wall.marker.dictionary': unknown ArUco dictionary '{name}'"
        )
    return cv2.aruco.getPredefinedDictionary(code)


def MakeMarkerImage(marker: MarkerConfig, size_px: int = TEXTURE_PX) -> np.ndarray:
    """An 8-bit grey image of the marker with its white margin."""
    dictionary = ArucoDictionary(marker.dictionary)
    if marker.id >= dictionary.bytesList.shape[0]:
        raise ScenarioError(
            f"scenario field 'wall.marker.id': {marker.id} is not in {marker.dictionary}"
        )
    inner = int(round(size_px * (1 - 2 * marker.texture_margin_fraction)))
    image = np.full((size_px, size_px), 255, np.uint8)
    start = (size_px - inner) // 2
    image[start:start + inner, start:start + inner] = cv2.aruco.generateImageMarker(
        dictionary, marker.id, inner
    )
    return image


def DetectMarkerIds(image: np.ndarray, dictionary_name: str) -> list[int]:
    """The ids of the markers of ``dictionary_name`` that OpenCV finds in ``image``."""
    detector = cv2.aruco.ArucoDetector(ArucoDictionary(dictionary_name))
    grey = image if image.ndim == 2 else cv2.cvtColor(image[..., :3], cv2.COLOR_RGB2GRAY)
    _, ids, _ = detector.detectMarkers(grey)
    return [] if ids is None else sorted(int(i) for i in ids.ravel())


def EnsureMarkerTexture(marker: MarkerConfig) -> Path:
    """The marker's texture file, checked to show the scenario's marker.

    Raises:
        ScenarioError: If the file is missing, unreadable, or shows another
            marker than the scenario's dictionary and id.
    """
    path = ResolveModelPath(marker.texture_file)
    if not path.is_file():
        raise ScenarioError(
            f"scenario field 'wall.marker.texture_file': file not found: {path}"
        )
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise ScenarioError(
            f"scenario field 'wall.marker.texture_file': not an image: {path}"
        )
    ids = DetectMarkerIds(image, marker.dictionary)
    if ids != [marker.id]:
        raise ScenarioError(
            f"scenario field 'wall.marker.texture_file': {path} shows markers {ids} of "
            f"{marker.dictionary}, expected [{marker.id}]"
        )
    return path


def MarkerObj(outer_m: float, thickness_m: float, texture_name: str = "marker.png",
              white_uv: float = 0.005) -> tuple[str, str]:
    """The marker's plate as a textured Wavefront OBJ box and its MTL: (obj text, mtl text).

    The box is ``outer_m`` square and ``thickness_m`` thick, centred on its
    frame M (which is aligned with the wall face's P): its front face (+Mz)
    shows the whole texture, image x along Mx and image rows down (-My), as
    the camera's plate (:func:`grinding.model.cell_model.AddMarkerVisual`)
    does; the other faces take the texture's white margin (the pixel at
    ``white_uv``).

    Args:
        outer_m: Side of the plate, the texture's white margin included [m].
        thickness_m: The plate's thickness [m].
        texture_name: The texture's file name, as the MTL names it.
        white_uv: A (u, v) coordinate in the texture's white margin.
    """
    a, t = outer_m / 2, thickness_m / 2
    corners = [(x, y, z) for z in (-t, t) for y in (-a, a) for x in (-a, a)]
    lines = ["mtllib marker.mtl", "o aruco_marker"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in corners]
    # 1-4: the front's UVs (the image's corners); 5: the white margin.
    lines += ["vt 0 0", "vt 1 0", "vt 0 1", "vt 1 1", f"vt {white_uv} {white_uv}"]
    lines += ["vn 0 0 1", "vn 0 0 -1", "vn 1 0 0", "vn -1 0 0", "vn 0 1 0", "vn 0 -1 0"]
    lines.append("usemtl marker")
    # Vertices: index = 1 + x + 2 y + 4 z (x, y, z in {0, 1} for -, +).
    front = [(5, 1), (6, 2), (8, 4), (7, 3)]
    lines += [_Face(front[0], front[1], front[2], 1), _Face(front[0], front[2], front[3], 1)]
    for quad, normal in (((1, 3, 4, 2), 2), ((2, 4, 8, 6), 3), ((1, 5, 7, 3), 4),
                         ((3, 7, 8, 4), 5), ((1, 2, 6, 5), 6)):
        v = [(i, 5) for i in quad]
        lines += [_Face(v[0], v[1], v[2], normal), _Face(v[0], v[2], v[3], normal)]
    mtl = f"newmtl marker\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nmap_Kd {texture_name}\n"
    return "\n".join(lines) + "\n", mtl


def _Face(a: tuple[int, int], b: tuple[int, int], c: tuple[int, int], normal: int) -> str:
    return "f " + " ".join(f"{v}/{uv}/{normal}" for v, uv in (a, b, c))


def MarkerMesh(marker: MarkerConfig, outer_m: float):
    """The marker's plate as a textured mesh held in memory (Drake's InMemoryMesh).

    The OBJ of :func:`MarkerObj` with its MTL and the marker's texture file
    (:func:`EnsureMarkerTexture`); Meshcat embeds the texture in what it
    sends, so a saved replay shows the marker offline.
    """
    from pydrake.common import MemoryFile
    from pydrake.geometry import InMemoryMesh, Mesh

    texture = EnsureMarkerTexture(marker)
    name = "marker" + texture.suffix.lower()
    obj, mtl = MarkerObj(outer_m, marker.thickness_m, name)
    mesh = InMemoryMesh(mesh_file=MemoryFile(obj, ".obj", "aruco_marker.obj"),
                        supporting_files={"marker.mtl": MemoryFile(mtl, ".mtl", "marker.mtl"),
                                          name: texture})
    return Mesh(mesh, 1.0)
