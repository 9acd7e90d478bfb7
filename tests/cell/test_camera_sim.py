"""grinding.cell.camera_sim: the simulated camera's pixel area, lens, blur and noise."""

import math

import cv2
import numpy as np

from conftest import quiet_scenario
from grinding.cell.camera_sim import AveragePixels, DegradeImage, LensDistortionMaps, RenderParams
from grinding.config import LoadScenario
from grinding.perception.camera_calibration import CameraCalibration, SimulatedCameraCalibration


def _scenario(*overrides):
    return quiet_scenario("camera.enabled=true", *overrides, name="Short")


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


def test_degrading_without_lens_blur_or_noise_is_the_pixel_average_on_a_copy():
    rgb = np.random.default_rng(0).integers(0, 256, (8, 6, 3), dtype=np.uint8)
    out = DegradeImage(rgb, 1, None, 0.0, 0.0, seed=1)
    np.testing.assert_array_equal(out, rgb)
    assert out is not rgb
    np.testing.assert_array_equal(DegradeImage(rgb, 2, None, 0.0, 0.0, 1), AveragePixels(rgb, 2))


def test_the_headlight_is_vtks_default_and_the_workshop_adds_two_lights():
    camera = LoadScenario().camera
    camera.lighting = "headlight"
    assert list(RenderParams(camera).lights) == []
    camera.lighting = "workshop"
    params = RenderParams(camera)
    assert [light.type for light in params.lights] == ["spot", "directional"]


def test_lens_distortion_maps_invert_opencv_projection():
    """A point OpenCV projects to u_d (with distortion) comes from its ideal pixel."""
    s = _scenario()
    calibration = SimulatedCameraCalibration(s.camera)
    K, dist = calibration.camera_matrix, calibration.distortion_coefficients
    map_x, map_y = LensDistortionMaps(calibration)
    rng = np.random.default_rng(1)
    p_C = np.column_stack([rng.uniform(-0.35, 0.35, 50), rng.uniform(-0.27, 0.27, 50),
                           np.ones(50)])
    u_d, _ = cv2.projectPoints(p_C, np.zeros(3), np.zeros(3), K, dist)
    u_d = u_d.reshape(-1, 2)
    ideal = (K @ p_C.T).T[:, :2]
    # Bilinear interpolation of the maps at u_d.
    sample = np.column_stack([
        cv2.remap(m, u_d[:, 0].astype(np.float32)[None], u_d[:, 1].astype(np.float32)[None],
                  cv2.INTER_LINEAR).ravel() for m in (map_x, map_y)])
    assert np.abs(sample - ideal).max() < 0.01
    assert np.abs(u_d - ideal).max() > 1.0  # the lens really distorts


def test_degrade_image_pixel_area_blur_and_noise():
    """DegradeImage against numpy: block means, the blur, the noise's statistics."""
    rng = np.random.default_rng(4)
    render = rng.integers(0, 256, size=(96, 128, 3), dtype=np.uint8)
    # Ideal optics: the image itself, never the caller's array.
    out = DegradeImage(render, 1, None, 0.0, 0.0, seed=1)
    np.testing.assert_array_equal(out, render)
    assert out is not render
    # Pixel area: 2 x 2 block means (to the nearest grey level).
    means = render.reshape(48, 2, 64, 2, 3).astype(float).mean(axis=(1, 3))
    area = DegradeImage(render, 2, None, 0.0, 0.0, seed=1)
    assert area.shape == (48, 64, 3) and area.dtype == np.uint8
    assert np.abs(area - means).max() <= 0.5 + 1e-9
    # Blur: a Gaussian kernel by hand, away from the borders.
    flat = np.full((64, 64, 3), 100, np.uint8)
    flat[32, 32] = 200
    blurred = DegradeImage(flat, 1, None, 1.0, 0.0, seed=1).astype(float)
    x = np.arange(-4, 5)
    g = np.exp(-x**2 / 2.0)
    g /= g.sum()
    np.testing.assert_allclose(blurred[28:37, 28:37, 0], 100 + 100 * np.outer(g, g), atol=0.51)
    # Noise: zero mean, the std asked for, saturated at 0 and 255, repeatable by seed.
    grey = np.full((240, 320, 3), 128, np.uint8)
    noisy = DegradeImage(grey, 1, None, 0.0, 3.0, seed=7).astype(float)
    assert abs(noisy.mean() - 128.0) < 0.05
    assert abs(noisy.std() - math.sqrt(9.0 + 1.0 / 12.0)) < 0.05  # + the rounding's
    np.testing.assert_array_equal(DegradeImage(grey, 1, None, 0.0, 3.0, seed=7), noisy)
    assert not np.array_equal(DegradeImage(grey, 1, None, 0.0, 3.0, seed=8), noisy)
    edges = DegradeImage(np.array([[[0, 255, 1]]] * 400, np.uint8), 1, None, 0.0, 3.0, 2)
    assert edges[..., 0].min() == 0 and edges[..., 1].max() == 255 and edges.dtype == np.uint8
