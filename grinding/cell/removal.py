"""What the grinding takes off the wall: a depth map from the contact's own pressure field.

Model. Where the spinning disc presses the wall with the pressure p and
slides over it at the speed v (the spindle's rotation plus the disc's own
motion, in the wall's plane), the grinding process dissipates the power
c p v per unit area (c: ``tool.tangential_force_coefficient``, the drag of
grinding.cell.process_force). The material takes the energy e_c
(``wall.specific_grinding_energy_J_per_mm3``) per volume removed, so the
wall recedes at

    dh/dt = c p v / e_c,

Preston's law with the coefficient k_p = c / e_c. Integrated over the
contact, the removal rate is the drag's power over e_c: the removed volume
times e_c is the grinding energy (the energy balance; tested). A spinning
disc pressed evenly grinds in place a hollow whose depth grows with the
radius (v = w rho); a pass of it leaves a cross-profile that is symmetric
about the pass, deepest at about 0.55 of the radius either side and a
fifth shallower on the pass's line.

Grid. The depth h [m] accumulates on square cells (``removal.cell_size_m``)
fixed in the real wall's face frame G (``RealWallPose``: the wall as the
cell builds it, which the controller may not know): over the bounding box
of the path's waypoints, widened by the disc's radius and
``removal.margin_m`` on every side, the cells' edges on multiples of the
cell size (:func:`RemovalGridFor`). Cell (i, j)
(row i along Gy, column j along Gx) is centred at
origin + ((j + 1/2) h, (i + 1/2) h).

Rasterisation. Each update samples the rate c p v at the centre of every
cell that the projection on the face of one of the contact surface's
triangles covers (GrindingProcess's ``contact_elements``: the pressure
field interpolated linearly from the triangle's vertices, exactly as the
field is defined; the sliding speed at the cell's centre), so the map's
shape is the field's, cell by cell. Its volume is the drag's: the samples
are scaled so that they sum to the triangles' c N_e v_e dt / e_c, the very
elements and speeds the drag's power is summed over (GrindingForce, at the
elements' centroids; the two quadratures of one integral differ by up to a
few per cent on a coarse contact mesh, and the faces of the disc's rim
that stand across the wall when the disc tilts into it project on no
cell), so the removed volume times e_c is the drag's energy, up to the
time sampling below. A point contact (no pressure field), or a contact
smaller than a cell, puts its volume in the cell its point lies in. What
falls outside the grid is kept apart (``OutsideVolume``).

Update rate and its error. The map is updated every
``RemovalUpdatePeriod`` (a few plant steps: per-step rasterisation would
cost as much as the contact solver), each update adding the rate sampled
at its start times the period: a Riemann sum, in time, of each cell's
rate. The rate is smooth along the path except where the disc's rim
crosses a cell (it jumps from the rim's rate c p w r / e_c to 0), so a
cell's depth is off by at most one period's worth of the rim's rate at each
of the two crossings of a pass: relative to the depth a pass leaves on its
line (c p w r^2 / (e_c V)), at most 2 V dt / r. With the disc travelling
at most half a cell per update (validated) and r = 62.5 mm: 1.6 % for
1 mm cells; the error alternates in sign from cell to cell (it depends on
where the cell's centre falls between two samples) and cancels in the
removed volume.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from grinding.cell.process_force import ContactElements, NoContactElements
from grinding.config import PathWaypoints, RemovalUpdatePeriod, Scenario
from grinding.framework.callback_times import StationBlock, Timed
from grinding.model.cell_model import RealWallPose, WallFacePose

J_PER_MM3 = 1e9  # J/m^3 per J/mm^3


@dataclass(frozen=True)
class RemovalGrid:
    """A grid of square cells on the real wall face, fixed in its frame G.

    Attributes:
        X_WG: (4, 4) the real wall face's pose in W (G's z: the outward normal).
        origin_m: (2,) the corner of cell (0, 0) in G, (x, y) [m].
        cell_m: the cells' side [m].
        shape: (rows along Gy, columns along Gx).
    """

    X_WG: np.ndarray
    origin_m: np.ndarray
    cell_m: float
    shape: tuple[int, int]

    @property
    def size(self) -> int:
        """The number of cells."""
        return self.shape[0] * self.shape[1]

    @property
    def cell_area_m2(self) -> float:
        return self.cell_m * self.cell_m

    def Centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(x (columns,), y (rows,)): the cells' centre coordinates in G [m]."""
        h = self.cell_m
        return (self.origin_m[0] + h * (np.arange(self.shape[1]) + 0.5),
                self.origin_m[1] + h * (np.arange(self.shape[0]) + 0.5))

    def Extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the grid in G [m] (matplotlib's ``extent``)."""
        x0, y0 = self.origin_m
        return (x0, x0 + self.shape[1] * self.cell_m, y0, y0 + self.shape[0] * self.cell_m)

    def ToWall(self, p_W: np.ndarray) -> np.ndarray:
        """Points in W (k, 3) as (x, y) in G (k, 2) (projected on the face)."""
        R, p = self.X_WG[:3, :3], self.X_WG[:3, 3]
        # einsum, not @: numpy's BLAS may start threads, which stall on a busy machine.
        return np.einsum("ij,jk->ik", np.atleast_2d(np.asarray(p_W, float)) - p, R[:, :2])

    def ToWorld(self, xy_G: np.ndarray) -> np.ndarray:
        """Points (x, y) on the face, in G (k, 2), as points in W (k, 3)."""
        xy = np.atleast_2d(np.asarray(xy_G, float))
        return self.X_WG[:3, 3] + np.einsum("ij,kj->ik", xy, self.X_WG[:3, :2])

    def CellIndex(self, xy_G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(flat indices (k,), inside (k,)): the cells the points (k, 2) lie in; -1 outside."""
        xy = np.atleast_2d(np.asarray(xy_G, float))
        j = np.floor((xy[:, 0] - self.origin_m[0]) / self.cell_m).astype(int)
        i = np.floor((xy[:, 1] - self.origin_m[1]) / self.cell_m).astype(int)
        inside = (i >= 0) & (i < self.shape[0]) & (j >= 0) & (j < self.shape[1])
        return np.where(inside, i * self.shape[1] + j, -1), inside

    def Arrays(self, prefix: str = "removal_") -> dict[str, np.ndarray]:
        """The grid as log entries (``X_WG``, ``<prefix>origin_m``, ``<prefix>cell_m``)."""
        return {"X_WG": self.X_WG.copy(), prefix + "origin_m": self.origin_m.copy(),
                prefix + "cell_m": np.array(self.cell_m)}

    @staticmethod
    def FromArrays(log, shape: tuple[int, int], prefix: str = "removal_") -> RemovalGrid:
        """The grid of a log written with :meth:`Arrays` (``shape``: the map's)."""
        return RemovalGrid(np.asarray(log["X_WG"], float),
                           np.asarray(log[prefix + "origin_m"], float),
                           float(log[prefix + "cell_m"]), tuple(int(n) for n in shape))


def RemovalGridFor(scenario: Scenario) -> RemovalGrid:
    """The removal map's grid: the path's waypoints' bounding box on the real wall, widened.

    The waypoints (on the wall the controller is told, ``wall``) are placed
    in W and projected on the real wall's face (``RealWallPose``); their
    bounding box there is widened by the disc's radius and ``removal.margin_m``
    on every side.
    """
    X_WP, X_WG = WallFacePose(scenario.wall), RealWallPose(scenario)
    waypoints = np.array([[x, y, 0.0] for x, y in PathWaypoints(scenario.task)])
    p_W = np.array([X_WP.multiply(p) for p in waypoints])
    xy = ((p_W - X_WG.translation()) @ X_WG.rotation().matrix())[:, :2]
    h = scenario.removal.cell_size_m
    pad = scenario.tool.disc_diameter_m / 2 + scenario.removal.margin_m
    # The cells' edges on multiples of h: a path given in round numbers has
    # its lines between cell centres, not on them.
    low = np.floor((xy.min(axis=0) - pad) / h + 1e-9) * h
    high = xy.max(axis=0) + pad
    columns, rows = (int(n) for n in np.ceil((high - low) / h - 1e-9))
    return RemovalGrid(X_WG.GetAsMatrix4(), low, h, (max(rows, 1), max(columns, 1)))


def RasteriseTriangles(grid: RemovalGrid, triangles_G: np.ndarray, values: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The cells whose centres lie inside triangles, with values interpolated linearly there.

    Scan conversion: row by row (cell centres on the line), each triangle's
    span between the two edges the row crosses. The spans are half-open
    (rows w_min <= w < w_max, columns x_left <= u < x_right, each edge's
    crossing computed from its lower end), so a cell centre on an edge two
    triangles share belongs to exactly one of them: triangles that tile a
    region cover each cell in it once.

    Args:
        grid: The grid.
        triangles_G: (m, 3, 2) the triangles' vertices, (x, y) in G [m].
        values: (m, 3) a field's values at the vertices.

    Returns:
        (flat cell indices (n,), the field at those centres (n,), the
        triangle each lies in (n,)). Degenerate triangles (no area) and
        slivers between cell centres cover no cell.
    """
    empty = np.zeros(0, int), np.zeros(0), np.zeros(0, int)
    if triangles_G.shape[0] == 0:
        return empty
    h = grid.cell_m
    rows, columns = grid.shape
    # Coordinates in cells: cell (i, j)'s centre at (u, w) = (j, i).
    u = (triangles_G[:, :, 0] - grid.origin_m[0]) / h - 0.5
    w = (triangles_G[:, :, 1] - grid.origin_m[1]) / h - 0.5
    du_b, dw_b = u[:, 1] - u[:, 0], w[:, 1] - w[:, 0]
    du_c, dw_c = u[:, 2] - u[:, 0], w[:, 2] - w[:, 0]
    det = du_b * dw_c - du_c * dw_b
    keep = np.abs(det) > 1e-9
    if not np.any(keep):
        return empty
    kept = np.flatnonzero(keep)
    u, w, values = u[keep], w[keep], values[keep]
    du_b, dw_b, du_c, dw_c, det = du_b[keep], dw_b[keep], du_c[keep], dw_c[keep], det[keep]
    # The field as a plane per triangle: f = k + g_u u + g_w w.
    f_b, f_c = values[:, 1] - values[:, 0], values[:, 2] - values[:, 0]
    g_u = (f_b * dw_c - f_c * dw_b) / det
    g_w = (f_c * du_b - f_b * du_c) / det
    k = values[:, 0] - g_u * u[:, 0] - g_w * w[:, 0]
    # Rows: w_min <= i < w_max, within the grid.
    i0 = np.maximum(np.ceil(w.min(axis=1)).astype(int), 0)
    i1 = np.minimum(np.ceil(w.max(axis=1)).astype(int), rows)
    n_rows = np.maximum(i1 - i0, 0)
    total = int(n_rows.sum())
    if total == 0:
        return empty
    t = np.repeat(np.arange(u.shape[0]), n_rows)
    i = i0[t] + np.arange(total) - np.repeat(np.cumsum(n_rows) - n_rows, n_rows)
    # Each edge from its lower end (so both triangles sharing it compute the
    # same crossing), crossed by rows lo <= i < hi.
    left = np.full(total, np.inf)
    right = np.full(total, -np.inf)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        lower = (w[:, a] < w[:, b]) | ((w[:, a] == w[:, b]) & (u[:, a] <= u[:, b]))
        u_lo, w_lo = np.where(lower, u[:, a], u[:, b]), np.where(lower, w[:, a], w[:, b])
        u_hi, w_hi = np.where(lower, u[:, b], u[:, a]), np.where(lower, w[:, b], w[:, a])
        crosses = (w_lo[t] <= i) & (i < w_hi[t])
        span = np.where(w_hi > w_lo, w_hi - w_lo, 1.0)
        x = u_lo[t] + (i - w_lo[t]) * ((u_hi - u_lo) / span)[t]
        left = np.where(crosses, np.minimum(left, x), left)
        right = np.where(crosses, np.maximum(right, x), right)
    ok = np.isfinite(left) & np.isfinite(right)
    j0 = np.where(ok, np.maximum(np.ceil(left), 0), 0).astype(int)
    j1 = np.where(ok, np.minimum(np.ceil(right), columns), 0).astype(int)
    width = np.maximum(j1 - j0, 0)
    cells_total = int(width.sum())
    if cells_total == 0:
        return empty
    pair = np.repeat(np.arange(total), width)
    j = np.repeat(j0, width) + np.arange(cells_total) - np.repeat(np.cumsum(width) - width, width)
    tp, ip = t[pair], i[pair]
    return ip * columns + j, k[tp] + g_u[tp] * j + g_w[tp] * ip, kept[tp]


def RemovalIncrement(grid: RemovalGrid, elements: ContactElements, specific_energy_J_per_m3: float,
                     dt: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The depth one update of ``dt`` adds: (flat cell indices (n,), depths (n,) [m], lost [m^3]).

    Each element removes c N_e v_e dt / e_c, its share of the drag's power
    (GrindingForce's) over e_c. The hydroelastic triangles' volume is spread
    over the cells their projections on the face cover, in proportion to the
    rate c p v at the cells' centres (module doc), so the map's shape is the
    field's and its volume the drag's; a point contact (or triangles that
    cover no cell centre at all, a contact smaller than a cell) put theirs
    in the cell their point lies in. ``lost`` is the volume of those outside
    the grid.
    """
    c = elements.coefficient
    k = elements.points_W.shape[0]
    if c == 0.0 or k == 0:
        return np.zeros(0, int), np.zeros(0), 0.0
    tri = elements.triangles_W
    m = tri.shape[0]
    # Every element's volume [m^3] (triangles first, then point contacts).
    volume = (c * dt / specific_energy_J_per_m3) * np.maximum(elements.normal_forces_N, 0.0) \
        * elements.sliding_speeds_m_per_s
    cells, p, _ = RasteriseTriangles(
        grid, grid.ToWall(tri.reshape(-1, 3)).reshape(-1, 3, 2), elements.vertex_pressures_Pa)
    columns, h = grid.shape[1], grid.cell_m
    x = grid.origin_m[0] + h * (cells % columns + 0.5)
    y = grid.origin_m[1] + h * (cells // columns + 0.5)
    # The disc's motion over the face is planar: a rotation about the normal
    # plus a translation (PlanarSlidingMotion), so the in-plane speed is
    # |(a_x - w_z y, a_y + w_z x)|.
    w_z, a = PlanarSlidingMotion(grid, elements)
    rate = np.maximum(p, 0.0) * np.hypot(a[0] - w_z * y, a[1] + w_z * x)
    sampled = float(rate.sum()) * grid.cell_area_m2
    spread = sampled > 0.0
    depth = rate * (float(volume[:m].sum()) / sampled) if spread else np.zeros(cells.size)
    # The rest (point contacts; the triangles if they cover no cell centre),
    # each in the cell its point lies in.
    rest = np.arange(m if spread else 0, k)
    rest = rest[volume[rest] > 0.0]
    lost = 0.0
    if rest.size:
        index, inside = grid.CellIndex(grid.ToWall(elements.points_W[rest]))
        lost = float(volume[rest][~inside].sum())
        cells = np.concatenate([cells, index[inside]])
        depth = np.concatenate([depth, volume[rest][inside] / grid.cell_area_m2])
    return cells, depth, lost


def PlanarSlidingMotion(grid: RemovalGrid, elements: ContactElements
                        ) -> tuple[float, np.ndarray]:
    """(w_z, a): the disc's sliding velocity on the face, v(x, y) = a + w_z z x (x, y), in G.

    The sliding velocity at a point x of the face is w x (x - p_WT) + v_B(x)
    (SlidingVelocities): the spin plus the tool body's motion, a rigid
    motion; its part in the face's plane, at points of the plane, is a
    rotation at w_z (the angular velocity's normal part) plus a translation a.
    """
    R, p_G = grid.X_WG[:3, :3], grid.X_WG[:3, 3]
    w_B, v_o = elements.V_WB[:3], elements.V_WB[3:]
    omega = elements.spin_W + w_B
    b = v_o - np.cross(elements.spin_W, elements.p_WT) - np.cross(w_B, elements.p_WB)
    a = R.T @ (np.cross(omega, p_G) + b)
    return float(R[:, 2] @ omega), a[:2]


@StationBlock
class MaterialRemoval(LeafSystem):
    """Accumulates the depth ground off the wall, from the contact's elements (module doc).

    .. pydrake_system::

        name: MaterialRemoval
        input_ports:
        - contact_elements
        output_ports:
        - depth_m

    State (discrete): the depth of every cell [m], row-major
    (``grid.shape``), and the volume that fell outside the grid [m^3],
    updated every ``update_period_s`` T from ``offset_s`` on: the update at
    offset + k T adds the rate then, times T, which stands for the interval
    [k T, (k + 1) T] when the offset is T / 2 (the midpoint rule; the
    default). ``depth_m`` is the depth vector; :meth:`DepthMap` gives it as
    the (rows, columns) map.
    """

    def __init__(self, grid: RemovalGrid, specific_energy_J_per_mm3: float,
                 update_period_s: float, offset_s: float | None = None):
        """
        Args:
            grid: The cells (RemovalGridFor).
            specific_energy_J_per_mm3: e_c [J/mm^3].
            update_period_s: The update period T [s] (RemovalUpdatePeriod).
            offset_s: The first update's time [s]; default T / 2.
        """
        super().__init__()
        if not (math.isfinite(specific_energy_J_per_mm3) and specific_energy_J_per_mm3 > 0):
            raise ValueError(f"the specific energy must be > 0, got {specific_energy_J_per_mm3}")
        self._grid = grid
        self._e = specific_energy_J_per_mm3 * J_PER_MM3
        self._period = float(update_period_s)
        self._elements = self.DeclareAbstractInputPort(
            "contact_elements", Value[object](NoContactElements()))
        self._depth = self.DeclareDiscreteState(BasicVector(np.zeros(grid.size)))
        self._lost = self.DeclareDiscreteState(1)
        offset = self._period / 2 if offset_s is None else float(offset_s)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, offset, Timed(self, self._update))
        self.DeclareStateOutputPort("depth_m", self._depth)

    def grid(self) -> RemovalGrid:
        return self._grid

    def update_period(self) -> float:
        return self._period

    def DepthMap(self, context) -> np.ndarray:
        """The depth [m] as a (rows, columns) map (a copy), from this system's context."""
        return context.get_discrete_state(self._depth).get_value().reshape(self._grid.shape).copy()

    def OutsideVolume(self, context) -> float:
        """The volume removed outside the grid so far [m^3]."""
        return float(context.get_discrete_state(self._lost).get_value()[0])

    def _update(self, context, discrete_state) -> None:
        elements = self._elements.Eval(context)
        cells, depth, lost = RemovalIncrement(self._grid, elements, self._e, self._period)
        if cells.size:
            low, high = int(cells.min()), int(cells.max()) + 1
            block = discrete_state.get_mutable_vector(self._depth).get_mutable_value()
            block[low:high] += np.bincount(cells - low, weights=depth, minlength=high - low)
        if lost:
            discrete_state.get_mutable_vector(self._lost).get_mutable_value()[0] += lost


def MakeMaterialRemoval(scenario: Scenario) -> MaterialRemoval:
    """The scenario's MaterialRemoval: its grid, e_c and update period, updating mid-period.

    The offset is the plant step nearest half the period, so the updates
    fall on plant steps (no extra stops of the simulator).
    """
    period, step = RemovalUpdatePeriod(scenario), scenario.plant.time_step
    return MaterialRemoval(RemovalGridFor(scenario),
                           scenario.wall.specific_grinding_energy_J_per_mm3, period,
                           offset_s=math.floor(period / step / 2 + 1e-9) * step)


