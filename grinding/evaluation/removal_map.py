"""The removal map of a run: its intended region, its metrics, and its estimate from measurements.

A simulated run's map is the cell's truth (grinding.cell.removal: the
contact's pressure field, cell by cell). A measured run (a real arm, or a
replay of its LCM log) has no pressure field: :func:`EstimatedRemovalMap`
rebuilds the map from the measured normal force, the centre of pressure of
the F/T wrench (``FtZeroMomentPoint``) and the commanded path, through the
pressure model of :func:`DiscPressure`, so a real run's map can be set
beside the simulated one.

The intended region (:func:`IntendedRegion`) is the area the disc's path
covers, shrunk by the disc's radius at the ends. For waypoints: the union,
over the segments between them, of the band the disc sweeps along the
segment (the disc's diameter wide, as long as the segment: the sweep less
its two half-disc caps, where the disc only partly passes); a single
waypoint: the disc there. For a raster: the patch it is laid over
(``task.raster``'s rectangle, which the disc centre covers): its passes'
band less a radius beyond the outer passes, where the rim alone grinds (a
taper every raster leaves, whatever its step-over; with it in the region the
uniformity would measure the patch's size, not the step-over). The metrics
over it (:func:`RemovalMetrics`):

- ``removed_volume_mm3``: the map's volume (all of it, not only the region);
- ``grinding_energy_J``: the integral of the drag's power (the process
  force's c sum N_e |v_e|, logged as ``process_power_W``), which equals
  ``removed_volume_mm3`` x e_c (the energy balance);
- ``removal_depth_mean_um``, ``_max_um``, ``_min_um`` over the region;
- ``removal_uniformity``: the depth's standard deviation over its mean in
  the region (0: even; a single pass's cross-profile alone gives about 0.3);
- ``removal_coverage_fraction``: the share of the region's cells ground to
  at least 10 % of the region's mean depth;
- ``removal_rate_mm3_per_s``: the removed volume over the time in contact
  (the true contact force above ``CONTACT_THRESHOLD_N``);
- ``removal_outside_grid_mm3``: what fell outside the map's grid (0 unless
  the disc left the path by more than ``removal.margin_m``);
- ``removal_estimated``: whether the map is an estimate (a measured log).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from grinding.cell.removal import J_PER_MM3, RemovalGrid, RemovalGridFor
from grinding.config import PathWaypoints, RemovalUpdatePeriod, Scenario
from grinding.evaluation.metrics import CONTACT_THRESHOLD_N
from grinding.model.cell_model import DesiredToolOrientation, WallFacePose

# Log entries of a removal map (grinding.evaluation.figures draws Fig. 12 from them).
REMOVAL_LOG_KEYS = ("removal_depth_m", "removal_region", "removal_origin_m", "removal_cell_m",
                    "X_WG", "removal_outside_m3", "removal_estimated")
# A cell counts as ground when its depth is at least this share of the mean.
COVERAGE_SHARE = 0.1


def IntendedRegion(scenario: Scenario, grid: RemovalGrid) -> np.ndarray:
    """The intended region's cells (module doc) as a (rows, columns) boolean mask.

    The path lies on the wall the controller is told (``wall``); its points
    are projected on the real wall's face, the grid's.
    """
    X_WP = WallFacePose(scenario.wall)

    def on_grid(points):
        return grid.ToWall(np.array([X_WP.multiply([x, y, 0.0]) for x, y in points]))

    raster = scenario.task.raster
    if raster is not None:
        (x0, y0), (a, b) = raster.origin_m, raster.size_m
        return PolygonMask(grid, on_grid([[x0, y0], [x0 + a, y0], [x0 + a, y0 + b],
                                          [x0, y0 + b]]))
    return BandMask(grid, on_grid(PathWaypoints(scenario.task)),
                    scenario.tool.disc_diameter_m / 2)


def PolygonMask(grid: RemovalGrid, corners_G: np.ndarray) -> np.ndarray:
    """The cells whose centres lie in a convex polygon (corners (k, 2) in G, in order)."""
    x, y = grid.Centres()
    X, Y = np.meshgrid(x, y)
    corners = np.asarray(corners_G, float)
    area = np.sum(corners[:, 0] * np.roll(corners[:, 1], -1)
                  - np.roll(corners[:, 0], -1) * corners[:, 1])
    mask = np.ones(grid.shape, bool)
    tolerance = 1e-9 * grid.cell_m  # the edges themselves are in
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        side = (b[0] - a[0]) * (Y - a[1]) - (b[1] - a[1]) * (X - a[0])
        mask &= np.sign(area) * side >= -tolerance * np.hypot(*(b - a))
    return mask


def BandMask(grid: RemovalGrid, waypoints_G: np.ndarray, radius: float) -> np.ndarray:
    """The union of the bands the disc sweeps along the segments (module doc), as a mask.

    Args:
        grid: The map's grid.
        waypoints_G: (k, 2) the path's waypoints in G [m].
        radius: The disc's radius [m].
    """
    x, y = grid.Centres()
    X, Y = np.meshgrid(x, y)
    points = np.asarray(waypoints_G, float).reshape(-1, 2)
    segments = [(a, b) for a, b in zip(points[:-1], points[1:], strict=True)
                if np.linalg.norm(b - a) > 1e-12]
    if not segments:
        return (X - points[0, 0]) ** 2 + (Y - points[0, 1]) ** 2 <= radius**2
    mask = np.zeros(grid.shape, bool)
    for a, b in segments:
        length = float(np.linalg.norm(b - a))
        e = (b - a) / length
        s = (X - a[0]) * e[0] + (Y - a[1]) * e[1]
        n = -(X - a[0]) * e[1] + (Y - a[1]) * e[0]
        mask |= (s >= 0.0) & (s <= length) & (np.abs(n) <= radius)
    return mask


def RemovalLog(scenario: Scenario, depth_m: np.ndarray, outside_m3: float,
               estimated: bool) -> dict[str, np.ndarray]:
    """The log entries of a removal map (REMOVAL_LOG_KEYS) on the scenario's grid."""
    grid = RemovalGridFor(scenario)
    depth_m = np.asarray(depth_m, float).reshape(grid.shape)
    region = IntendedRegion(scenario, grid)
    return {"removal_depth_m": depth_m, "removal_region": region, **grid.Arrays(),
            "removal_outside_m3": np.array(float(outside_m3)),
            "removal_estimated": np.array(bool(estimated))}


def RemovalMetrics(log: Mapping[str, np.ndarray]) -> dict:
    """The removal's metrics (module doc) from a log with a map and ``process_power_W``.

    Without a map (``removal.enabled`` false), every metric is NaN (and
    ``removal_estimated`` None).
    """
    keys = ("removed_volume_mm3", "grinding_energy_J", "removal_depth_mean_um",
            "removal_depth_max_um", "removal_depth_min_um", "removal_uniformity",
            "removal_coverage_fraction", "removal_rate_mm3_per_s", "removal_outside_grid_mm3")
    if "removal_depth_m" not in log:
        return {**dict.fromkeys(keys, math.nan), "removal_estimated": None}
    depth = np.asarray(log["removal_depth_m"], float)
    region = np.asarray(log["removal_region"], bool)
    cell = float(log["removal_cell_m"])
    t = np.asarray(log["t"], float)
    power = np.nan_to_num(np.asarray(log["process_power_W"], float).reshape(-1))
    d = depth[region]
    mean = float(d.mean()) if d.size else math.nan
    volume = float(depth.sum()) * cell * cell * 1e9
    touching = np.asarray(log["F_contact"], float) > CONTACT_THRESHOLD_N
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2] if t.size > 1 else 0.0))
    contact_time = float(dt[touching].sum())
    return {
        "removed_volume_mm3": volume,
        "grinding_energy_J": float(np.sum(power * dt)),
        "removal_depth_mean_um": 1e6 * mean,
        "removal_depth_max_um": 1e6 * float(d.max()) if d.size else math.nan,
        "removal_depth_min_um": 1e6 * float(d.min()) if d.size else math.nan,
        "removal_uniformity": float(d.std()) / mean if mean > 0 else math.nan,
        "removal_coverage_fraction": (float(np.mean(d >= COVERAGE_SHARE * mean))
                                      if mean > 0 else 0.0),
        "removal_rate_mm3_per_s": volume / contact_time if contact_time > 0 else math.nan,
        "removal_outside_grid_mm3": float(log["removal_outside_m3"]) * 1e9,
        "removal_estimated": bool(log["removal_estimated"]),
    }


def _ClippedLinearTable(samples: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """(e / r, d / r) of the pressure k (xi - d)_+ over a unit disc, d from -1 to 0.999.

    e is its centre of pressure's distance from the centre along xi (chord
    integrals: dA = 2 sqrt(1 - x^2) dx at xi = x).
    """
    d = np.concatenate([[-1.0], np.linspace(-1.0, 0.999, samples)[1:]])
    x = np.linspace(-1.0, 1.0, 4001)
    chord = 2.0 * np.sqrt(np.clip(1.0 - x * x, 0.0, None))
    p = np.clip(x[None, :] - d[:, None], 0.0, None) * chord[None, :]
    return (p * x[None, :]).sum(axis=1) / p.sum(axis=1), d


_TABLE = _ClippedLinearTable()


def DiscPressure(points: np.ndarray, radius: float, force_N: float, cop: np.ndarray,
                 cell_area_m2: float) -> np.ndarray:
    """The pressure [Pa] at points of a flat disc from its normal force and centre of pressure.

    The model: a flat, rigid disc pressed into an elastic (Winkler) layer,
    as the simulated cell's wall is: the pressure is proportional to the
    local penetration, so linear over the disc where it presses, zero where
    it does not, p(xi) = max(0, a + b . xi). Its two parameters follow from
    the force and the centre of pressure z (b along z): for |z| <= r / 4
    the disc presses everywhere, p = F / (pi r^2) (1 + 4 z . xi / r^2); off
    centre beyond that, p = k (xi . z / |z| - d)_+ with d such that the
    centre of pressure is at z (tabulated, monotonic), up to 0.99 r. The
    pressures are scaled so that they sum to F over the points (each
    ``cell_area_m2``).

    Args:
        points: (k, 2) points on the disc face, relative to its centre [m].
        radius: r [m].
        force_N: F, the normal force (<= 0: no pressure).
        cop: (2,) the centre of pressure relative to the disc centre [m]
            (NaN: at the centre).
        cell_area_m2: The area each point stands for [m^2].
    """
    if not force_N > 0.0:
        return np.zeros(len(points))
    z = np.nan_to_num(np.asarray(cop, float))
    e = min(float(np.hypot(*z)) / radius, 0.99)
    unit = z / (e * radius) if e > 0 else np.zeros(2)
    along = (points[:, 0] * unit[0] + points[:, 1] * unit[1]) / radius
    if e <= 0.25:
        p = 1.0 + 4.0 * e * along
    else:
        d = float(np.interp(e, *_TABLE))
        p = np.clip(along - d, 0.0, None)
    total = float(p.sum()) * cell_area_m2
    return p * (force_N / total) if total > 0 else np.zeros(len(points))


def EstimatedRemovalMap(scenario: Scenario, t: np.ndarray, force_N: np.ndarray,
                        cop_T: np.ndarray, r_d_W: np.ndarray, r_d_dot_W: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """The removal map estimated from the measured force and the commanded path.

    The disc is taken where the path commands it (centre ``r_d_W``, moving
    at ``r_d_dot_W``), flat on the wall with T's axes as commanded
    (``DesiredToolOrientation``), pressing with the measured normal force,
    its pressure over the face from ``DiscPressure`` (the centre of pressure
    ``cop_T``, from ``FtZeroMomentPoint``, in T). Over every
    ``RemovalUpdatePeriod`` (the samples averaged: the force, its centre of
    pressure weighted by it, the position and velocity), the rate
    c p v / e_c at the centre of every cell under the disc (v: the spin
    w rho plus the path's speed) times the period is added to the cell, as
    the cell's truth does it (grinding.cell.removal).

    Args:
        scenario: The run's scenario (the tool, e_c, the grid).
        t: (N,) sample times [s].
        force_N: (N,) the measured normal force [N].
        cop_T: (N, 2) the centre of pressure in T [m] (NaN: none).
        r_d_W, r_d_dot_W: (N, 3) the commanded disc face centre and its
            velocity [m, m/s].

    Returns:
        (depth map (rows, columns) [m] on RemovalGridFor's grid, the drag's
        power (N,) by the same model [W]).
    """
    grid = RemovalGridFor(scenario)
    tool = scenario.tool
    radius, h = tool.disc_diameter_m / 2, grid.cell_m
    rows, columns = grid.shape
    c = tool.tangential_force_coefficient
    e_c = scenario.wall.specific_grinding_energy_J_per_mm3 * J_PER_MM3
    R_GW = grid.X_WG[:3, :3].T
    R_GT = R_GW @ DesiredToolOrientation(scenario)
    w_z = tool.spindle_rpm * 2.0 * math.pi / 60.0 * float(R_GT[2, 2])
    t = np.asarray(t, float)
    F = np.nan_to_num(np.asarray(force_N, float).reshape(-1))
    F = np.where(F > CONTACT_THRESHOLD_N, F, 0.0)
    cop = np.asarray(cop_T, float) @ R_GT[:2, :2].T
    centre = grid.ToWall(r_d_W)
    velocity = np.asarray(r_d_dot_W, float) @ R_GW.T
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2] if t.size > 1 else 0.0))
    step = max(1, int(round(RemovalUpdatePeriod(scenario) / (np.median(dt) if t.size > 1
                                                              else 1.0))))
    n = int(math.ceil(radius / h)) + 1
    offsets = np.arange(-n, n + 1)
    depth = np.zeros(grid.shape)
    power = np.zeros(t.size)
    for start in range(0, t.size, step):
        block = slice(start, min(start + step, t.size))
        f = F[block]
        if not np.any(f > 0.0):
            continue
        weights = np.isfinite(cop[block]).all(axis=1) & (f > 0.0)
        z = (f[weights] @ cop[block][weights] / f[weights].sum() if np.any(weights)
             else np.zeros(2))
        # The cells whose centres lie on the disc, and their offsets from its centre.
        x_c, y_c = centre[block].mean(axis=0)
        j0 = int(np.floor((x_c - grid.origin_m[0]) / h))
        i0 = int(np.floor((y_c - grid.origin_m[1]) / h))
        jj, ii = np.meshgrid(np.clip(j0 + offsets, 0, columns - 1),
                             np.clip(i0 + offsets, 0, rows - 1))
        xi = np.stack([grid.origin_m[0] + h * (jj.ravel() + 0.5) - x_c,
                       grid.origin_m[1] + h * (ii.ravel() + 0.5) - y_c], axis=1)
        on = (np.hypot(xi[:, 0], xi[:, 1]) <= radius) \
            & np.repeat(np.isin(offsets + i0, np.arange(rows)), offsets.size) \
            & np.tile(np.isin(offsets + j0, np.arange(columns)), offsets.size)
        xi, cells_i, cells_j = xi[on], ii.ravel()[on], jj.ravel()[on]
        p = DiscPressure(xi, radius, float(f.mean()), z, h * h)
        a = velocity[block].mean(axis=0)
        speed = np.hypot(a[0] - w_z * xi[:, 1], a[1] + w_z * xi[:, 0])
        mean_power = c * float(np.sum(p * speed)) * h * h  # (no BLAS: its threads stall)
        power[block] = mean_power * f / float(f.mean())
        depth[cells_i, cells_j] += c * p * speed / e_c * float(dt[block].sum())
    return depth, power
