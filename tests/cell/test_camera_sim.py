"""grinding.cell.camera_sim: the simulated camera's pixel area, lens, blur and noise."""

import cv2
import numpy as np
import pytest

from grinding.cell.camera_sim import AveragePixels, DegradeImage, LensDistortionMaps, RenderParams
from grinding.config import LoadScenario
from grinding.perception.camera_calibration import CameraCalibration


def _Calibration(dist, w=40, h=30, f=50.0):
    K = np.array([[f, 0.0, w / 2], [0.0, f, h / 2], [0.0, 0.0, 1.0]])
    return CameraCalibration(K, np.asarray(dist, float), w, h)


def test_average_pixels_is_the_mean_of_each_block_and_drops_the_remainder():
    image = np.arange(5 * 4 * 3, dtype=np.uint8).reshape(5, 4, 3)
    out = AveragePixels(image, 2)
    assert out.shape == (2, 2, 3)  # the fifth row left out
    expected = image[:4].reshape(2, 2, 2, 2, 3).astype(float).mean(axis=(1, 3))
    np.testing.assert_allclose(out, expected, atol=0.5)  # rounded to uint8
    assert AveragePixels(image, 1) is image


def test_without_distortion_the_lens_maps_are_the_identity():
    map_x, map_y = LensDistortionMaps(_Calibration(np.zeros(5)))
    assert map_x.shape == (30, 40) and map_x.dtype == np.float32
    u, v = np.meshgrid(np.arange(40), np.arange(30))
    np.testing.assert_allclose(map_x, u, atol=1e-4)
    np.testing.assert_allclose(map_y, v, atol=1e-4)


def test_the_lens_maps_invert_opencvs_projection():
    calibration = _Calibration([-0.3, 0.1, 0.0, 0.0, 0.0])
    map_x, map_y = LensDistortionMaps(calibration)
    # A corner pixel of the distorted image shows the ideal image's pixel farther out
    # (barrel distortion), which OpenCV's model projects back onto that corner.
    ideal = np.array([map_x[2, 3], map_y[2, 3]], float)
    assert ideal[0] < 3 and ideal[1] < 2
    K = calibration.camera_matrix
    ray = np.linalg.solve(K, [ideal[0], ideal[1], 1.0])
    projected, _ = cv2.projectPoints(ray.reshape(1, 1, 3), np.zeros(3), np.zeros(3), K,
                                     calibration.distortion_coefficients)
    np.testing.assert_allclose(projected.ravel(), [3.0, 2.0], atol=1e-3)


def test_degrading_without_lens_blur_or_noise_is_the_pixel_average_on_a_copy():
    rgb = np.random.default_rng(0).integers(0, 256, (8, 6, 3), dtype=np.uint8)
    out = DegradeImage(rgb, 1, None, 0.0, 0.0, seed=1)
    np.testing.assert_array_equal(out, rgb)
    assert out is not rgb
    np.testing.assert_array_equal(DegradeImage(rgb, 2, None, 0.0, 0.0, 1), AveragePixels(rgb, 2))


def test_the_noise_has_its_std_and_the_same_seed_gives_the_same_frame():
    grey = np.full((120, 160, 3), 128, np.uint8)
    a = DegradeImage(grey, 1, None, 0.0, 3.0, seed=7)
    b = DegradeImage(grey, 1, None, 0.0, 3.0, seed=7)
    c = DegradeImage(grey, 1, None, 0.0, 3.0, seed=8)
    np.testing.assert_array_equal(a, b)
    assert np.any(a != c)
    assert a.astype(float).std() == pytest.approx(3.0, rel=0.1)
    assert a.astype(float).mean() == pytest.approx(128.0, abs=0.2)


def test_the_headlight_is_vtks_default_and_the_workshop_adds_two_lights():
    camera = LoadScenario().camera
    camera.lighting = "headlight"
    assert list(RenderParams(camera).lights) == []
    camera.lighting = "workshop"
    params = RenderParams(camera)
    assert [light.type for light in params.lights] == ["spot", "directional"]
