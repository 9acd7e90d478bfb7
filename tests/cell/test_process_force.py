"""The grinding process's drag from the pressure field, and the spindle's vibration."""

import math

import numpy as np
import pytest

from grinding.cell.process_force import (
    GrindingForce,
    InPlaneSliding,
    PlaneProjector,
    SlidingMotion,
    SlidingVelocities,
    TriangleElements,
    _FanTriangles,
)

R = 0.0625  # disc radius [m]
C = 0.3  # tangential force coefficient
W = 1152.0  # spindle speed [rad/s]


def _Disc(pressure, n_r=120, n_theta=240):
    """Polar elements of a disc centred at 0 in the plane z = 0: (N_e, x_e)."""
    r_edges = np.linspace(0.0, R, n_r + 1)
    th_edges = np.linspace(0.0, 2 * np.pi, n_theta + 1)
    r = 0.5 * (r_edges[1:] + r_edges[:-1])
    th = 0.5 * (th_edges[1:] + th_edges[:-1])
    rr, tt = np.meshgrid(r, th, indexing="ij")
    area = (0.5 * (r_edges[1:] ** 2 - r_edges[:-1] ** 2))[:, None] * np.diff(th_edges)[None, :]
    x = np.stack([rr * np.cos(tt), rr * np.sin(tt), np.zeros_like(rr)], axis=-1).reshape(-1, 3)
    return (pressure(x) * area.ravel()), x


Z = np.array([0.0, 0.0, 1.0])


def test_uniform_pressure_gives_no_side_force_and_the_closed_form_torque():
    p0 = 8000.0  # [Pa]
    N_e, x = _Disc(lambda x: np.full(len(x), p0))
    v = SlidingVelocities(x, np.zeros(3), W * Z)
    F, tau, power = GrindingForce(N_e, x, v, Z, np.zeros(3), C)
    N = p0 * math.pi * R**2
    assert N_e.sum() == pytest.approx(N, rel=1e-9)
    assert np.linalg.norm(F) < 1e-9 * N
    # tau = -c p int r dA z = -c N (2 R / 3) z; power = c p w int r dA.
    np.testing.assert_allclose(tau, [0.0, 0.0, -C * N * 2 * R / 3], rtol=1e-4, atol=1e-9)
    assert power == pytest.approx(C * N * W * 2 * R / 3, rel=1e-4)


@pytest.mark.parametrize("a", [0.3, 1.0])
def test_linear_pressure_gives_the_closed_form_side_force(a):
    # p = p0 (1 + a x / R): the drag's net force is -c N a / 3 along y
    # (perpendicular to the pressure's gradient), its torque unchanged.
    p0 = 8000.0
    N_e, x = _Disc(lambda x: p0 * (1 + a * x[:, 0] / R))
    v = SlidingVelocities(x, np.zeros(3), W * Z)
    F, tau, _ = GrindingForce(N_e, x, v, Z, np.zeros(3), C)
    N = p0 * math.pi * R**2
    np.testing.assert_allclose(F, [0.0, -C * N * a / 3, 0.0], rtol=1e-3, atol=1e-6 * N)
    assert tau[2] == pytest.approx(-C * N * 2 * R / 3, rel=1e-4)
    # The opposite spin turns the side force around.
    F_back, _, _ = GrindingForce(N_e, x, SlidingVelocities(x, np.zeros(3), -W * Z), Z,
                                 np.zeros(3), C)
    np.testing.assert_allclose(F_back, -F, rtol=1e-9, atol=1e-9)


def test_drag_is_in_the_wall_plane_and_opposes_sliding():
    rng = np.random.default_rng(3)
    n = np.array([0.0, 0.6, 0.8])
    x = rng.uniform(-0.05, 0.05, size=(50, 3))
    v = rng.normal(size=(50, 3))
    N_e = rng.uniform(0.0, 2.0, size=50)
    F, _, power = GrindingForce(N_e, x, v, n, np.zeros(3), C)
    assert abs(F @ n) < 1e-12
    v_plane = v - np.outer(v @ n, n)
    assert power == pytest.approx(C * N_e @ np.linalg.norm(v_plane, axis=1))
    # Without normal force or coefficient, nothing.
    assert np.all(GrindingForce(np.zeros(50), x, v, n, np.zeros(3), C)[0] == 0.0)
    assert np.all(GrindingForce(N_e, x, v, n, np.zeros(3), 0.0)[0] == 0.0)


def test_sliding_velocity_adds_the_body_motion():
    x = np.array([[0.01, 0.0, 0.0]])
    p_WT = np.zeros(3)
    v = SlidingVelocities(x, p_WT, W * Z, V_WB=np.array([0, 0, 0, 0.015, 0, 0]),
                          p_WB=np.zeros(3))
    np.testing.assert_allclose(v[0], [0.015, W * 0.01, 0.0])


def test_drag_and_sliding_match_the_element_by_element_sums():
    # Against numpy's cross products element by element (the module sums them
    # as matrix products): random points, spin, body motion, off-origin centre.
    rng = np.random.default_rng(11)
    x = rng.uniform(-0.05, 0.05, size=(40, 3)) + [0.4, -0.2, 0.6]
    p_WT, p_WB = np.array([0.41, -0.19, 0.6]), np.array([0.3, -0.1, 0.7])
    spin, V_WB = W * np.array([0.0, 0.6, 0.8]), rng.normal(size=6)
    v = SlidingVelocities(x, p_WT, spin, V_WB, p_WB)
    expected = (np.cross(spin, x - p_WT) + V_WB[3:] + np.cross(V_WB[:3], x - p_WB))
    np.testing.assert_allclose(v, expected, rtol=1e-12, atol=1e-9)
    n = np.array([0.0, 0.6, 0.8])
    # The block's in-plane form, at once, against projecting numpy's.
    v_plane, speed = InPlaneSliding(x, SlidingMotion(p_WT, spin, V_WB, p_WB), PlaneProjector(n))
    np.testing.assert_allclose(v_plane, expected - np.outer(expected @ n, n), atol=1e-9)
    np.testing.assert_allclose(speed, np.linalg.norm(v_plane, axis=1), rtol=1e-12)
    N_e = rng.uniform(0.0, 2.0, size=40)
    F, tau, _ = GrindingForce(N_e, x, v, n, p_WT, C)
    v_plane = v - np.outer(v @ n, n)
    f = -C * N_e[:, None] * v_plane / np.linalg.norm(v_plane, axis=1)[:, None]
    np.testing.assert_allclose(F, f.sum(axis=0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(tau, np.cross(x - p_WT, f).sum(axis=0), rtol=1e-9, atol=1e-12)


def test_triangle_elements_match_numpy():
    rng = np.random.default_rng(5)
    tri, p = rng.normal(size=(30, 3, 3)), rng.uniform(0.0, 1e5, size=(30, 3))
    area, centroid, mean = TriangleElements(tri, p)
    np.testing.assert_allclose(
        area, 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]),
                                   axis=1), rtol=1e-12)
    np.testing.assert_allclose(centroid, tri.mean(axis=1), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(mean, p.mean(axis=1), rtol=1e-12)


def test_fan_triangles_split_polygons():
    # A triangle and a pentagon: 1 + 3 triangles sharing each polygon's first vertex.
    tri = _FanTriangles((3, 0, 1, 2, 5, 3, 4, 5, 6, 7))
    np.testing.assert_array_equal(tri, [[0, 1, 2], [3, 4, 5], [3, 5, 6], [3, 6, 7]])


