"""The material removal: closed forms, the energy balance, the map's metrics and its estimate."""

import math

import numpy as np
import pytest
import yaml
from pydrake.common.value import Value
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from grinding.cell.process_force import ContactElements, SlidingVelocities, TriangleElements
from grinding.cell.removal import (
    J_PER_MM3,
    MaterialRemoval,
    RasteriseTriangles,
    RemovalGrid,
    RemovalGridFor,
    RemovalIncrement,
)
from grinding.config import LoadScenario
from grinding.config.paths import ModelsDir
from grinding.evaluation.removal_map import (
    BandMask,
    DiscPressure,
    EstimatedRemovalMap,
    IntendedRegion,
    RemovalMetrics,
)

R = 0.0625  # disc radius [m]
C = 0.2  # tangential force coefficient
W = 1152.0  # spindle speed [rad/s]
E_C = 10.0  # specific grinding energy [J/mm^3]
P0 = 8000.0  # pressure [Pa]
Z = np.array([0.0, 0.0, 1.0])
PROCESS_SPEC = ModelsDir().parent / "benchmarks" / "process.yaml"


def _DiscTriangles(centre=(0.0, 0.0), n_r=10, n_t=96, turn=0.3):
    """A disc of radius R in the plane z = 0, as triangles of a polar mesh (turned by ``turn``)."""
    rs = np.linspace(0.0, R, n_r + 1)
    ts = np.linspace(0.0, 2 * np.pi, n_t + 1) + turn

    def point(r, t):
        return [centre[0] + r * np.cos(t), centre[1] + r * np.sin(t), 0.0]

    triangles = []
    for i in range(n_r):
        for k in range(n_t):
            a, b = point(rs[i], ts[k]), point(rs[i + 1], ts[k])
            c, d = point(rs[i + 1], ts[k + 1]), point(rs[i], ts[k + 1])
            triangles.append([a, b, c])
            if i > 0:
                triangles.append([a, c, d])
    return np.array(triangles)


def _Elements(centre=(0.0, 0.0), velocity=(0.0, 0.0), pressure=None) -> ContactElements:
    """A flat disc at ``centre`` pressed on the wall z = 0, spinning at W, moving at ``velocity``.

    (Its pressure uniform, or ``pressure`` of the vertices' (x, y).)
    """
    tri = _DiscTriangles(centre)
    p = np.full(tri.shape[:2], P0) if pressure is None else pressure(tri[..., :2])
    area, x, p_mean = TriangleElements(tri, p)
    p_WT = np.array([*centre, 0.0])
    V = np.array([0.0, 0.0, 0.0, *velocity, 0.0])
    v = SlidingVelocities(x, p_WT, W * Z, V, p_WT)
    return ContactElements(tri, p, x, area, area * p_mean, np.linalg.norm(v[:, :2], axis=1), C,
                           W * Z, p_WT, V, p_WT, Z)


def _Grid(x0=-0.07, y0=-0.07, columns=140, rows=140, cell=0.001) -> RemovalGrid:
    return RemovalGrid(np.eye(4), np.array([x0, y0]), cell, (rows, columns))


class _MovingDisc(LeafSystem):
    """Outputs the ContactElements of the disc (turn 0: symmetric about y = 0) moving along x."""

    def __init__(self, x0: float, speed: float):
        super().__init__()
        base = _Elements()
        tri = _DiscTriangles(turn=0.0)

        def calc(context, out):
            shift = np.array([x0 + speed * context.get_time(), 0.0, 0.0])
            V = np.array([0.0, 0.0, 0.0, speed, 0.0, 0.0])
            x = base.points_W + shift
            v = SlidingVelocities(x, shift, W * Z, V, shift)
            out.set_value(ContactElements(
                tri + shift, base.vertex_pressures_Pa, x, base.areas_m2, base.normal_forces_N,
                np.linalg.norm(v[:, :2], axis=1), C, W * Z, shift, V, shift, Z))

        self.DeclareAbstractOutputPort("contact_elements", lambda: Value[object](base), calc)


def _Pass(grid, x0, speed, duration, period):
    builder = DiagramBuilder()
    disc = builder.AddSystem(_MovingDisc(x0, speed))
    removal = builder.AddSystem(MaterialRemoval(grid, E_C, period))
    builder.Connect(disc.get_output_port(), removal.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    return removal.DepthMap(removal.GetMyContextFromRoot(simulator.get_context()))


def test_a_disc_pressed_evenly_and_spinning_in_place_grinds_depth_proportional_to_radius():
    # dh/dt = c p w rho / e_c: after T, h(rho) = c p w rho T / e_c, cell by cell.
    grid = _Grid()
    removal = MaterialRemoval(grid, E_C, update_period_s=0.01)
    context = removal.CreateDefaultContext()
    removal.get_input_port().FixValue(context, Value[object](_Elements()))
    simulator = Simulator(removal, context)
    T = 0.5
    simulator.AdvanceTo(T)
    depth = removal.DepthMap(simulator.get_context())
    x, y = grid.Centres()
    X, Y = np.meshgrid(x, y)
    rho = np.hypot(X, Y)
    inside = rho < R * math.cos(math.pi / 96) - 1e-4  # within the polygonal disc
    expected = C * P0 * W * rho / (E_C * J_PER_MM3) * T
    # Proportional to the radius cell by cell; the constant is the drag's
    # (its centroid sum over the polygonal mesh: within 0.1 % of the disc's).
    ratio = depth[inside] / expected[inside]
    np.testing.assert_allclose(ratio, ratio.mean(), rtol=1e-9)
    assert ratio.mean() == pytest.approx(1.0, rel=1e-3)
    assert np.all(depth[rho > R + 1e-3] == 0.0)
    # The rim is ground deepest, the centre not at all.
    assert depth[inside].max() > 0.95 * C * P0 * W * R * T / (E_C * J_PER_MM3)


def _CrossProfile(y: np.ndarray, speed: float) -> np.ndarray:
    """The depth a pass of a spinning disc at even pressure leaves across it [m].

    h(y) = c p w / (e_c V) int_{-a}^{a} sqrt(x^2 + y^2) dx, a = sqrt(R^2 - y^2),
    = c p w / (e_c V) (a R + y^2 ln((a + R) / |y|)).
    """
    a = np.sqrt(np.clip(R**2 - y**2, 0.0, None))
    y = np.maximum(np.abs(y), 1e-12)
    return C * P0 * W / (E_C * J_PER_MM3 * speed) * (a * R + y**2 * np.log((a + R) / y))


SPEED = 0.03  # [m/s]
PERIOD = 0.016  # [s]: the disc travels 0.48 mm (half a cell) per update


@pytest.fixture(scope="module")
def straight_pass():
    """The map of a pass from x = -80 mm to 80 mm (the cells at x = 0 see all of the disc)."""
    grid = _Grid(x0=-0.15, y0=-0.07, columns=300, rows=140)
    depth = _Pass(grid, -0.08, SPEED, duration=0.16 / SPEED, period=PERIOD)
    x, y = grid.Centres()
    return depth[:, np.argmin(np.abs(x - 0.0))], y  # across the middle of the pass


@pytest.mark.slow
def test_a_straight_pass_leaves_the_closed_form_symmetric_cross_profile(straight_pass):
    profile, y = straight_pass
    # Symmetric about the pass's line (the grid is: row i mirrors row -1 - i),
    # but for the path's speed, which adds to the spin's on one side and takes
    # from it on the other: V / (w rho) < 0.1 % here.
    np.testing.assert_allclose(profile, profile[::-1], rtol=2e-3, atol=1e-9 * profile.max())
    # The closed form, within the update rate's bound (2 V dt / R = 1.5 %) and
    # the polygonal disc's (its rim at cos(pi/96) R), up to 0.9 R.
    core = np.abs(y) < 0.9 * R
    np.testing.assert_allclose(profile[core], _CrossProfile(y[core], SPEED), rtol=0.02)
    # Its shape: shallower on the line than at 0.55 R, nothing beyond R.
    assert profile[np.argmin(np.abs(y))] < 0.9 * profile.max()
    assert abs(y[np.argmax(profile)]) == pytest.approx(0.55 * R, abs=0.05 * R)
    assert np.all(profile[np.abs(y) > R + 1e-3] == 0.0)


@pytest.mark.slow
def test_the_update_period_errs_within_its_bound(straight_pass):
    # Against the closed form (the limit of a vanishing period), where the
    # polygonal rim changes the chord by less than 0.2 %: within 2 V dt / R
    # (module doc of grinding.cell.removal), and the error is not nothing.
    profile, y = straight_pass
    middle = np.abs(y) < 0.5 * R
    error = np.abs(profile[middle] / _CrossProfile(y[middle], SPEED) - 1.0)
    bound = 2 * SPEED * PERIOD / R
    assert np.max(error) <= bound + 0.002
    assert np.max(error) > 0.1 * bound


def test_the_removed_volume_is_the_drag_energy_over_e_c():
    # The energy balance of one update: the map gains the drag's power x dt /
    # e_c (GrindingForce's third value, from the elements' centroids),
    # whatever the pressure's shape, with a point contact beside the
    # triangles, and what falls off the grid counted apart.
    grid = _Grid()
    for pressure in (None, lambda xy: P0 * (1.0 + 0.8 * xy[..., 0] / R)):
        elements = _Elements(pressure=pressure)
        cells, depth, lost = RemovalIncrement(grid, elements, E_C * J_PER_MM3, 0.01)
        volume = depth.sum() * grid.cell_area_m2
        assert lost == 0.0 and len(np.unique(cells)) == cells.size
        assert volume * E_C * J_PER_MM3 == pytest.approx(elements.Power() * 0.01, rel=1e-9)
        # The shape is the field's: on the tilted pressure's loaded side, deeper.
        x, _ = grid.Centres()
        side = x[cells % grid.shape[1]]
        if pressure is not None:
            assert depth[side > 0.03].mean() > 2 * depth[side < -0.03].mean()
    e = _Elements()
    points = np.array([[0.0, 0.01, 0.0], [0.2, 0.0, 0.0]])  # on the grid, off it
    with_points = ContactElements(
        e.triangles_W, e.vertex_pressures_Pa, np.vstack([e.points_W, points]),
        np.concatenate([e.areas_m2, [0.0, 0.0]]), np.concatenate([e.normal_forces_N, [5, 7]]),
        np.concatenate([e.sliding_speeds_m_per_s, [10.0, 20.0]]), C, e.spin_W, e.p_WT, e.V_WB,
        e.p_WB, Z)
    cells, depth, lost = RemovalIncrement(grid, with_points, E_C * J_PER_MM3, 0.01)
    scale = C * 0.01 / (E_C * J_PER_MM3)
    assert lost == pytest.approx(scale * 7 * 20.0, rel=1e-12)
    total = depth.sum() * grid.cell_area_m2 + lost
    assert total * E_C * J_PER_MM3 == pytest.approx(with_points.Power() * 0.01, rel=1e-9)
    index, _ = grid.CellIndex(points[:1, :2])
    assert depth[cells == index[0]].sum() * grid.cell_area_m2 > scale * 5 * 10.0


def test_rasterised_triangles_that_tile_cover_each_cell_once():
    # Two triangles sharing a diagonal through cell centres (the worst case).
    grid = _Grid(x0=0.0, y0=0.0, columns=10, rows=10)
    square = np.array([[[0.0005, 0.0005], [0.0095, 0.0005], [0.0095, 0.0095]],
                       [[0.0005, 0.0005], [0.0095, 0.0095], [0.0005, 0.0095]]])
    cells, value, owner = RasteriseTriangles(grid, square, np.ones((2, 3)))
    assert len(cells) == len(np.unique(cells))
    # Cell centres on the square's left and bottom edges are in, on its right and top out.
    assert len(cells) == 9 * 9
    # A linear field is interpolated exactly: f = x + 2 y at the vertices.
    f = square[..., 0] + 2 * square[..., 1]
    cells, value, _ = RasteriseTriangles(grid, square, f)
    xc, yc = grid.Centres()
    np.testing.assert_allclose(value, xc[cells % 10] + 2 * yc[cells // 10], atol=1e-12)


def _Log(depth, region, cell=0.001, power=None, t=None):
    t = np.linspace(0.0, 10.0, 5001) if t is None else t
    return {"removal_depth_m": depth, "removal_region": region, "removal_cell_m": np.array(cell),
            "removal_outside_m3": np.array(0.0), "removal_estimated": np.array(False), "t": t,
            "process_power_W": np.full(t.size, 100.0) if power is None else power,
            "F_contact": np.where(t > 2.0, 80.0, 0.0)}


def _ProcessBound(metric: str, op: str) -> float:
    return yaml.safe_load(PROCESS_SPEC.read_text())["bounds"][metric][op]


def test_metrics_of_an_even_map_and_of_a_two_level_map():
    region = np.zeros((100, 200), bool)
    region[20:80, 50:150] = True
    even = np.where(region, 20e-6, 0.0)
    m = RemovalMetrics(_Log(even, region))
    assert m["removal_depth_mean_um"] == pytest.approx(20.0)
    assert m["removal_depth_min_um"] == m["removal_depth_max_um"] == pytest.approx(20.0)
    assert m["removal_uniformity"] == pytest.approx(0.0, abs=1e-12)
    assert m["removal_coverage_fraction"] == 1.0
    assert m["removed_volume_mm3"] == pytest.approx(20e-3 * 60 * 100)  # mm deep x mm^2
    # 100 W for 10 s (the last sample's interval counts), in contact for 8 s.
    assert m["grinding_energy_J"] == pytest.approx(100.0 * 10.002, rel=1e-9)
    assert m["removal_rate_mm3_per_s"] == pytest.approx(m["removed_volume_mm3"] / 8.0, rel=1e-3)
    # Half the region at 10 um, half at 30 um: mean 20, std 10.
    two = even.copy()
    two[20:50, 50:150] = 10e-6
    two[50:80, 50:150] = 30e-6
    m = RemovalMetrics(_Log(two, region))
    assert m["removal_depth_mean_um"] == pytest.approx(20.0)
    assert m["removal_uniformity"] == pytest.approx(0.5)
    assert m["removal_coverage_fraction"] == 1.0
    assert m["removal_outside_grid_mm3"] == 0.0 and m["removal_estimated"] is False


def test_a_missed_stripe_fails_the_uniformity_and_coverage_bounds():
    # A fifth of the region not ground at all (a step-over wider than the
    # disc): coverage 0.8, std / mean = sqrt(0.2 x 0.8) / 0.8 = 0.5.
    region = np.zeros((100, 200), bool)
    region[20:80, 50:150] = True
    depth = np.where(region, 20e-6, 0.0)
    depth[44:56, 50:150] = 0.0  # 12 of 60 rows
    m = RemovalMetrics(_Log(depth, region))
    assert m["removal_coverage_fraction"] == pytest.approx(0.8)
    assert m["removal_uniformity"] == pytest.approx(0.5)
    assert m["removal_depth_min_um"] == 0.0
    assert m["removal_uniformity"] > _ProcessBound("removal_uniformity", "max")
    assert m["removal_coverage_fraction"] < _ProcessBound("removal_coverage_fraction", "min")


def test_a_log_without_a_map_has_no_removal_metrics():
    m = RemovalMetrics({"t": np.zeros(3)})
    assert math.isnan(m["removed_volume_mm3"]) and m["removal_estimated"] is None


def test_the_intended_region_of_a_point_a_stroke_and_a_raster():
    grid = _Grid(x0=-0.2, y0=-0.2, columns=400, rows=400)
    area = grid.cell_area_m2
    point = BandMask(grid, np.zeros((1, 2)), R)
    assert point.sum() * area == pytest.approx(math.pi * R**2, rel=0.01)
    stroke = BandMask(grid, np.array([[-0.05, 0.0], [0.05, 0.0]]), R)
    assert stroke.sum() * area == pytest.approx(0.1 * 2 * R, rel=0.02)
    corner = BandMask(grid, np.array([[-0.05, 0.0], [0.05, 0.0], [0.05, 0.1]]), R)
    assert corner.sum() * area == pytest.approx((0.1 + 0.1) * 2 * R - (2 * R) ** 2 / 4,
                                                rel=0.02)
    # A raster's: its patch (the rectangle its disc centre covers).
    s = LoadScenario(overrides=["task.waypoints_m=null", "task.raster.origin_m=[-0.1, -0.05]",
                                "task.raster.size_m=[0.2, 0.1]",
                                "task.raster.step_over_m=0.03125"])
    grid = RemovalGridFor(s)
    region = IntendedRegion(s, grid)
    x, y = grid.Centres()
    X, Y = np.meshgrid(x, y)
    patch = (X >= -0.1) & (X <= 0.1) & (Y >= -0.05) & (Y <= 0.05)
    assert np.array_equal(region, patch)
    # On a real wall that deviates from the plan, the same patch, turned a little.
    tilted = LoadScenario(overrides=[*s_overrides(s), "wall_deviation.yaw_deg=3"])
    grid = RemovalGridFor(tilted)
    assert IntendedRegion(tilted, grid).sum() == pytest.approx(patch.sum(), rel=0.02)


def s_overrides(s):
    """The raster of ``s`` as overrides."""
    r = s.task.raster
    return ["task.waypoints_m=null", f"task.raster.origin_m={r.origin_m}",
            f"task.raster.size_m={r.size_m}", f"task.raster.step_over_m={r.step_over_m}"]


def test_the_disc_pressure_model_holds_the_force_and_the_centre_of_pressure():
    h = 0.001
    n = int(R / h)
    u = h * (np.arange(-n, n) + 0.5)
    U, V = np.meshgrid(u, u)
    on = U**2 + V**2 <= R**2
    xi = np.stack([U[on], V[on]], axis=1)
    for cop in ([0.0, 0.0], [0.01, 0.0], [0.0, -0.015], [0.03, 0.02], [-0.05, 0.0]):
        p = DiscPressure(xi, R, 80.0, np.array(cop), h * h)
        assert p.min() >= 0.0
        assert p.sum() * h * h == pytest.approx(80.0, rel=1e-9)
        np.testing.assert_allclose(xi.T @ p / p.sum(), cop, atol=3e-4)
    # Centred: even; within R / 4 the disc presses everywhere; beyond, it lifts.
    assert np.ptp(DiscPressure(xi, R, 80.0, np.zeros(2), h * h)) == pytest.approx(0.0, abs=1e-9)
    assert DiscPressure(xi, R, 80.0, np.array([0.015, 0.0]), h * h).min() > 0.0
    assert (DiscPressure(xi, R, 80.0, np.array([0.03, 0.0]), h * h) == 0.0).mean() > 0.1
    assert np.all(DiscPressure(xi, R, 0.0, np.zeros(2), h * h) == 0.0)


def test_the_estimate_of_an_even_straight_pass_is_the_closed_form():
    # A measured log: 80 N centred, the command moving at 15 mm/s along x.
    s = LoadScenario(overrides=["task.waypoints_m=[[-0.08, 0.0], [0.08, 0.0]]"])
    speed = 0.015
    t = np.arange(0.0, 0.16 / speed, 0.002)
    X_WP = RemovalGridFor(s).X_WG
    x = -0.08 + speed * t
    r_d = X_WP[:3, 3] + np.outer(x, X_WP[:3, 0])
    v = np.outer(np.full(t.size, speed), X_WP[:3, 0])
    F = np.full(t.size, 80.0)
    depth, power = EstimatedRemovalMap(s, t, F, np.zeros((t.size, 2)), r_d, v)
    grid = RemovalGridFor(s)
    xc, yc = grid.Centres()
    profile = depth[:, np.argmin(np.abs(xc))]
    c = s.tool.tangential_force_coefficient
    w = s.tool.spindle_rpm * 2 * math.pi / 60
    e_c = s.wall.specific_grinding_energy_J_per_mm3 * J_PER_MM3
    p = 80.0 / (math.pi * R**2)
    expected = _CrossProfile(yc, speed) * (c * p * w) / (C * P0 * W) * (E_C * J_PER_MM3) / e_c
    core = np.abs(yc) < 0.9 * R
    np.testing.assert_allclose(profile[core], expected[core], rtol=0.03)
    # The energy balance of the estimate: power c F (2/3 R) w, and the volume.
    assert power[t.size // 2] == pytest.approx(c * 80.0 * 2 / 3 * R * w, rel=0.01)
    volume = depth.sum() * grid.cell_area_m2
    assert volume * e_c == pytest.approx(np.sum(power) * 0.002, rel=1e-6)
