"""grinding.model.aruco_marker: the wall's ArUco marker, its texture and its plate."""

import dataclasses

import cv2
import numpy as np
import pytest

from grinding.config import LoadScenario, ScenarioError
from grinding.model.aruco_marker import (
    ArucoDictionary,
    DetectMarkerIds,
    EnsureMarkerTexture,
    MakeMarkerImage,
    MarkerObj,
)

MARKER = LoadScenario().wall.marker


def test_a_made_marker_is_detected_as_its_id_with_its_white_margin():
    image = MakeMarkerImage(MARKER, 200)
    assert image.shape == (200, 200) and image.dtype == np.uint8
    assert DetectMarkerIds(image, MARKER.dictionary) == [MARKER.id]
    assert np.all(image[0] == 255) and np.all(image[:, -1] == 255)  # the margin
    other = dataclasses.replace(MARKER, id=MARKER.id + 1)
    assert DetectMarkerIds(MakeMarkerImage(other, 200), MARKER.dictionary) == [MARKER.id + 1]
    colour = cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    assert DetectMarkerIds(colour, MARKER.dictionary) == [MARKER.id]
    assert DetectMarkerIds(np.full((100, 100), 255, np.uint8), MARKER.dictionary) == []


def test_an_unknown_dictionary_or_an_id_beyond_it_names_the_field():
    with pytest.raises(ScenarioError, match="'wall.marker.dictionary': unknown ArUco"):
        ArucoDictionary("DICT_9X9_1")
    with pytest.raises(ScenarioError, match="'wall.marker.dictionary'"):
        ArucoDictionary("getPredefinedDictionary")  # an attribute of cv2.aruco, not one
    with pytest.raises(ScenarioError, match="'wall.marker.id': 50 is not in DICT_4X4_50"):
        MakeMarkerImage(dataclasses.replace(MARKER, dictionary="DICT_4X4_50", id=50))


def test_the_texture_is_checked_to_show_the_scenarios_marker(tmp_path):
    assert EnsureMarkerTexture(MARKER).is_file()
    missing = dataclasses.replace(MARKER, texture_file=str(tmp_path / "none.png"))
    with pytest.raises(ScenarioError, match="'wall.marker.texture_file': file not found"):
        EnsureMarkerTexture(missing)
    (tmp_path / "bad.png").write_text("not a png")
    with pytest.raises(ScenarioError, match="not an image"):
        EnsureMarkerTexture(dataclasses.replace(MARKER, texture_file=str(tmp_path / "bad.png")))
    wrong = dataclasses.replace(MARKER, id=MARKER.id + 1)
    cv2.imwrite(str(tmp_path / "wrong.png"), MakeMarkerImage(wrong, 200))
    with pytest.raises(ScenarioError, match=rf"shows markers \[{MARKER.id + 1}\]"):
        EnsureMarkerTexture(dataclasses.replace(MARKER, texture_file=str(tmp_path / "wrong.png")))


def test_the_plate_is_a_box_of_its_size_with_the_texture_on_its_front():
    obj, mtl = MarkerObj(0.1, 0.002, "m.png")
    vertices = np.array([[float(x) for x in line.split()[1:]] for line in obj.splitlines()
                         if line.startswith("v ")])
    np.testing.assert_allclose(vertices.min(axis=0), [-0.05, -0.05, -0.001])
    np.testing.assert_allclose(vertices.max(axis=0), [0.05, 0.05, 0.001])
    assert "map_Kd m.png" in mtl
