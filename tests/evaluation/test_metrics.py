"""The metrics: each on a synthetic log with a known answer, and a case where its bound fails."""

import math

import numpy as np
import pytest

from grinding.evaluation.metrics import CentreOfPressure, ComputeMetrics, FtZeroMomentPoint

RADIUS = 0.0625
N_W = np.array([0.0, 0.0, 1.0])


def _Wrench(points, forces, about):
    """Resultant force and its moment about ``about`` of point forces."""
    F = forces.sum(axis=0)
    M = np.cross(points - about, forces).sum(axis=0)
    return F, M


def test_centre_of_pressure_is_the_normal_force_weighted_mean_point():
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(-0.05, 0.05, (30, 2)), np.zeros(30)])
    normal = rng.uniform(0.5, 3.0, 30)
    # In-plane forces (friction, the process's drag) add moments about n only:
    # they must not move the centre of pressure.
    tangential = np.column_stack([rng.normal(size=(30, 2)), np.zeros(30)])
    forces = tangential + np.outer(normal, N_W)
    about = np.array([0.01, -0.02, 0.0])
    F, M = _Wrench(points, forces, about)
    cop = CentreOfPressure(F[None], M[None], N_W)[0]
    np.testing.assert_allclose(cop + about, normal @ points / normal.sum(), atol=1e-12)
    # No normal force: no centre.
    assert np.all(np.isnan(CentreOfPressure(tangential[:1], np.zeros((1, 3)), N_W)))


def test_centre_of_pressure_sees_a_tilt_the_area_centroid_does_not():
    # A disc pressed with a linear pressure (a slight tilt): the area centroid
    # of the patch stays at the centre, the centre of pressure moves by R a / 4.
    r = np.linspace(0, RADIUS, 60)[1:]
    th = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    rr, tt = np.meshgrid(r, th)
    pts = np.column_stack([(rr * np.cos(tt)).ravel(), (rr * np.sin(tt)).ravel(),
                           np.zeros(rr.size)])
    area = rr.ravel()  # polar area element ~ r dr dth
    a = 0.5
    normal = area * (1 + a * pts[:, 0] / RADIUS)
    F, M = _Wrench(pts, np.outer(normal, N_W), np.zeros(3))
    cop = CentreOfPressure(F[None], M[None], N_W)[0]
    assert cop[0] == pytest.approx(RADIUS * a / 4, rel=0.02)
    assert abs(area @ pts[:, 0] / area.sum()) < 1e-12


def test_ft_zero_moment_point_recovers_the_point_of_the_wall_force():
    rng = np.random.default_rng(2)
    d, m, com = 0.17, 2.58, np.array([0.0, 0.0, 0.08])
    for _ in range(5):
        # A random sensor orientation; the wall pushes (mostly along -Sz) at
        # a point on the face z = d.
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        R_WS = q * np.sign(np.linalg.det(q))
        point = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), d])
        f_wall = np.array([rng.normal(scale=10), rng.normal(scale=10), -80.0])
        g_S = R_WS.T @ np.array([0.0, 0.0, -9.81])
        f = f_wall + m * g_S
        tau = np.cross(point, f_wall) + np.cross(com, m * g_S)
        zmp = FtZeroMomentPoint(np.concatenate([tau, f])[None], R_WS[None], m, com, d)[0]
        np.testing.assert_allclose(zmp, point[:2], atol=1e-12)


def _Log(n=3001, dt=0.01):
    """A run: contact at 2 s, impact latched at 2.2 s, ramp w = 1 s, path to 30 s."""
    t = np.arange(n) * dt
    F_d = np.clip((t - 2.2) / 1.0, 0.0, 1.0) * 80.0
    F_contact = np.where(t >= 2.0, F_d + 1.0, 0.0)
    F_contact[(t >= 2.0) & (t < 2.1)] = 30.0  # the touch-down's peak
    F_filtered = np.where(t >= 2.0, F_d - 0.5, 0.0)
    zmp = np.where((t >= 2.0)[:, None], np.array([0.004, -0.003]), np.nan)
    return {
        "t": t, "F_d": F_d, "F_contact": F_contact, "F_filtered": F_filtered,
        "r_d": np.zeros((n, 3)), "p": np.zeros((n, 3)), "v": np.zeros((n, 3)), "R_WP": np.eye(3),
        "zmp_T": zmp, "zmp_ft_T": zmp.copy(), "disc_radius": np.array(RADIUS),
        "tau_wrist_external": np.zeros((n, 2)), "t_impact": np.full(n, 2.2),
        "D_wall": np.full(n, 0.01), "D_wall_true": np.full(n, np.nan),
    }


def _Metrics(log):
    return ComputeMetrics(log, ramp_time_s=1.0, grinding_start_s=4.0, grinding_end_s=30.0,
                          transition_start_m=0.05)


def test_force_metrics_and_their_windows():
    m = _Metrics(_Log())
    assert m["first_contact_time_s"] == pytest.approx(2.0)
    assert m["ramp_end_time_s"] == pytest.approx(3.2)
    assert m["touchdown_peak_N"] == pytest.approx(81.0)  # the ramp's end, F_d + 1
    # The ramp's error is largest at the touch-down (30 N at F_d = 0).
    assert m["force_error_ramp_max_N"] == pytest.approx(30.0)
    assert m["force_error_true_rms_N"] == pytest.approx(1.0)
    assert m["force_error_true_max_N"] == pytest.approx(1.0)
    assert m["force_error_rms_N"] == pytest.approx(0.5)
    assert m["contact_force_min_grinding_N"] == pytest.approx(81.0)
    assert m["cop_max_offset_mm"] == pytest.approx(5.0)
    assert m["cop_median_offset_mm"] == pytest.approx(5.0)
    assert m["zmp_inside_fraction"] == 1.0 and m["zmp_ft_inside_fraction"] == 1.0
    assert not m["contact_lost_in_grinding"]


def test_a_touch_down_peak_before_the_ramp_is_reported():
    log = _Log()
    log["F_contact"][(log["t"] >= 2.0) & (log["t"] < 2.05)] = 120.0
    m = _Metrics(log)
    assert m["touchdown_peak_N"] == pytest.approx(120.0)
    assert m["touchdown_peak_N"] > 1.05 * 80.0  # the closed-loop bound fails


def test_the_zmp_bound_fails_when_the_centre_of_pressure_walks_to_the_rim():
    log = _Log()
    t = log["t"]
    rim = (t >= 10.0) & (t < 16.0)  # 6 s of the 26.8 s grinding window
    log["zmp_T"][rim] = [0.07, 0.0]
    log["zmp_ft_T"][rim] = [0.0, -0.066]
    m = _Metrics(log)
    grinding = (t >= 3.2) & (t <= 30.0)
    expected = 1.0 - rim.sum() / grinding.sum()
    assert m["zmp_inside_fraction"] == pytest.approx(expected)
    assert m["zmp_ft_inside_fraction"] == pytest.approx(expected)
    assert m["zmp_inside_fraction"] < 0.95
    assert m["cop_max_offset_mm"] == pytest.approx(70.0)


def test_no_contact_counts_as_outside_and_as_lost():
    log = _Log()
    gap = (log["t"] >= 20.0) & (log["t"] < 21.0)
    log["F_contact"][gap] = 0.0
    log["zmp_T"][gap] = np.nan
    m = _Metrics(log)
    assert m["zmp_inside_fraction"] < 1.0
    assert m["contact_lost_in_grinding"]
    assert m["contact_force_min_grinding_N"] == 0.0
    assert m["force_error_true_max_N"] == pytest.approx(80.0)


def test_a_run_without_contact_has_no_force_metrics():
    log = _Log()
    log["F_contact"][:] = 0.0
    log["t_impact"][:] = np.inf
    m = _Metrics(log)
    assert math.isnan(m["first_contact_time_s"]) and math.isnan(m["touchdown_peak_N"])
    assert math.isnan(m["force_error_true_rms_N"]) and m["contact_lost_in_grinding"]


# The impact metrics (ImpactMetrics): a soft and a hard touch-down at 2 ms, each
# metric read on both, and the old peak that cannot tell them apart.

def _Touchdown(speed_mm_s: float, spike_N: float, bounces: int = 0, ramp_start_s: float = 1.0,
               F_0: float = 0.0):
    """A 500 Hz approach along -z onto a wall at z = 0: contact at t = 1 s, F_d's ramp
    (w = 1 s to 80 N) from ``ramp_start_s``, the force F_d + a decaying spike, ``bounces``
    brief contact losses in the first 0.1 s."""
    dt = 0.002
    t = np.arange(0.0, 3.0, dt)
    v = np.zeros((t.size, 3))
    v[t < 1.0, 2] = -speed_mm_s / 1000.0
    F_d = np.where(t > ramp_start_s, F_0 + (80.0 - F_0) * np.clip(t - ramp_start_s, 0, 1), 0.0)
    F_d[(t > 0.5) & (t <= ramp_start_s)] = F_0  # held at F_0 until the ramp
    after = np.clip(t - 1.0, 0.0, None)
    F = np.where(t >= 1.0, F_d + spike_N * np.exp(-after / 0.01), 0.0)
    for k in range(bounces):
        F[(t >= 1.02 + 0.02 * k) & (t < 1.025 + 0.02 * k)] = 0.0
    return {"t": t, "F_contact": F, "F_d": F_d, "v_true": v, "n_real_W": np.array([0, 0, 1.0]),
            "v": np.zeros_like(v), "R_WP": np.eye(3)}


def test_the_impact_metrics_tell_a_hard_touch_down_from_a_soft_one():
    from grinding.evaluation.metrics import IMPACT_WINDOW_S, ImpactMetrics

    soft = ImpactMetrics(_Touchdown(2.0, 1.0), ramp_time_s=1.0)
    hard = ImpactMetrics(_Touchdown(50.0, 25.0, bounces=2, ramp_start_s=0.8), ramp_time_s=1.0)
    assert soft["contact_speed_mm_s"] == pytest.approx(2.0)
    assert hard["contact_speed_mm_s"] == pytest.approx(50.0)
    assert soft["impact_excess_N"] == pytest.approx(1.0)
    assert hard["impact_excess_N"] == pytest.approx(25.0, abs=0.1)
    # The excess's integral: 25 N decaying with 10 ms, the bounces' gaps left out.
    assert hard["impact_impulse_Ns"] == pytest.approx(25.0 * 0.01, rel=0.25)
    assert soft["impact_impulse_Ns"] == pytest.approx(1.0 * 0.01, rel=0.2)
    assert soft["touchdown_contact_losses"] == 0 and hard["touchdown_contact_losses"] == 2
    # The ramp began 0.2 s before the touch (in free space), or just at it.
    assert hard["ramp_lead_s"] == pytest.approx(0.2, abs=0.003)
    assert soft["ramp_lead_s"] == pytest.approx(0.0, abs=0.003)
    # A bound of 3 mm/s, 2 N, no loss: the hard touch-down fails each of them.
    assert hard["contact_speed_mm_s"] > 3 and hard["impact_excess_N"] > 2
    assert soft["contact_speed_mm_s"] <= 3 and soft["impact_excess_N"] <= 2
    # A spike after the window is not the impact's.
    late = _Touchdown(2.0, 1.0)
    late["F_contact"][np.argmax(late["t"] >= 1.0 + IMPACT_WINDOW_S + 0.01)] += 30.0
    assert ImpactMetrics(late, ramp_time_s=1.0)["impact_excess_N"] == pytest.approx(1.0)


def test_the_old_peak_cannot_see_the_impact_the_excess_sees():
    from grinding.evaluation.metrics import ImpactMetrics

    logs = [_Touchdown(2.0, 1.0), _Touchdown(50.0, 25.0)]
    for log in logs:
        log.update({"F_filtered": log["F_d"], "r_d": np.zeros((log["t"].size, 3)),
                    "p": np.zeros((log["t"].size, 3)), "zmp_T": np.zeros((log["t"].size, 2)),
                    "zmp_ft_T": np.zeros((log["t"].size, 2)), "disc_radius": np.array(RADIUS),
                    "tau_wrist_external": np.zeros((log["t"].size, 2)),
                    "t_impact": np.full(log["t"].size, 1.0), "D_wall": np.zeros(log["t"].size)})
    soft, hard = (ComputeMetrics(log, 1.0, 2.5, 3.0, 0.05) for log in logs)
    # Both peaks are the ramp's end, F_final: the peak says nothing of the impact.
    assert soft["touchdown_peak_N"] == pytest.approx(hard["touchdown_peak_N"], abs=0.01)
    assert hard["impact_excess_N"] - soft["impact_excess_N"] > 20.0
    assert soft["impact_excess_N"] == ImpactMetrics(logs[0], 1.0)["impact_excess_N"]


def test_the_ramp_lead_counts_from_F_0_held_before_the_ramp():
    from grinding.evaluation.metrics import ImpactMetrics

    # F_d holds F_0 = 6 N from 0.5 s (in free space) and ramps only at 1.05 s,
    # after the touch at 1 s: the ramp began after the contact.
    held = ImpactMetrics(_Touchdown(2.0, 1.0, ramp_start_s=1.05, F_0=6.0), 1.0,
                         initial_force_N=6.0)
    assert held["ramp_lead_s"] == pytest.approx(-0.05, abs=0.003)
    # Read with F_0 = 0, the same log's "ramp" begins at 0.5 s, in free space.
    assert ImpactMetrics(_Touchdown(2.0, 1.0, ramp_start_s=1.05, F_0=6.0), 1.0)[
        "ramp_lead_s"] == pytest.approx(0.5, abs=0.003)


def test_no_contact_no_impact():
    from grinding.evaluation.metrics import ImpactMetrics

    log = _Touchdown(2.0, 1.0)
    log["F_contact"][:] = 0.0
    m = ImpactMetrics(log, 1.0)
    assert math.isnan(m["contact_speed_mm_s"]) and math.isnan(m["impact_excess_N"])
    assert m["touchdown_contact_losses"] == 0
