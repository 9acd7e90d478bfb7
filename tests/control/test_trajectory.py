"""Tests of grinding/trajectory.py: the jerk-limited trapezoidal generator.

Units: m, s (m/s, m/s^2, m/s^3) throughout.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from grinding.control.trajectory import PathTrajectory, SmoothTrapezoid, TrajectoryGenerator

RTOL = 1e-9

# (L, v_max, a_max, j_max, which limits the profile reaches)
CASES = {
    "long": (1.0, 0.5, 1.0, 10.0, "va"),  # D(v_max) = 0.3 <= L
    "paper": (0.1, 0.015, 0.1, 1.0, "va"),  # paper's v_max, a_max
    "long_v_only": (1.0, 0.05, 1.0, 10.0, "v"),  # v_max j_max < a_max^2
    "medium": (0.2, 0.5, 1.0, 10.0, "a"),  # 2 a^3/j^2 = 0.02 <= L < 0.3
    "short": (0.005, 0.5, 1.0, 10.0, ""),  # L < 2 a^3 / j^2
    "very_short": (1e-6, 0.015, 0.1, 1.0, ""),
}


def _dense(profile, n=20001):
    """Samples over [-0.05 T, 1.05 T] (including the clamped ends)."""
    T = profile.duration
    t = np.linspace(-0.05 * T, 1.05 * T, n)
    samples = np.array([profile.eval(ti) for ti in t])
    return t, samples[:, 0], samples[:, 1], samples[:, 2]


@pytest.mark.parametrize("name", CASES)
def test_limits_hold_and_are_reached(name):
    L, v_max, a_max, j_max, reached = CASES[name]
    dut = SmoothTrapezoid(L, v_max, a_max, j_max)
    t, s, v, a = _dense(dut)
    dt = t[1] - t[0]
    assert np.all(np.abs(v) <= v_max * (1 + RTOL))
    assert np.all(np.abs(a) <= a_max * (1 + RTOL))
    jerk = np.diff(a) / dt
    assert np.all(np.abs(jerk) <= j_max * (1 + 1e-6))
    # The profile is tight: it reaches exactly the limits it should.
    assert math.isclose(v.max(), v_max, rel_tol=1e-6) == ("v" in reached)
    assert math.isclose(a.max(), a_max, rel_tol=1e-6) == ("a" in reached)
    assert math.isclose(-a.min(), a.max(), rel_tol=1e-6)  # symmetric decel


@pytest.mark.parametrize("name", CASES)
def test_acceleration_continuous_and_rest_to_rest(name):
    L, v_max, a_max, j_max, _ = CASES[name]
    dut = SmoothTrapezoid(L, v_max, a_max, j_max)
    t, s, v, a = _dense(dut)
    dt = t[1] - t[0]
    assert np.all(np.abs(np.diff(a)) <= j_max * dt * (1 + 1e-6) + 1e-15)
    assert np.all(np.abs(np.diff(v)) <= a_max * dt * (1 + 1e-6) + 1e-15)
    assert dut.eval(0.0) == (0.0, 0.0, 0.0)
    assert dut.eval(-1.0) == (0.0, 0.0, 0.0)
    assert dut.eval(dut.duration) == (L, 0.0, 0.0)
    assert dut.eval(dut.duration + 1.0) == (L, 0.0, 0.0)
    # Near the ends the state leaves/reaches rest on the jerk ramp: no jump.
    eps = 1e-4 * dut.duration
    for te, se in ((eps, 0.0), (dut.duration - eps, L)):
        s_e, v_e, a_e = dut.eval(te)
        assert abs(s_e - se) <= j_max * eps**3 / 6 * (1 + 1e-6) + 1e-15 * L
        assert abs(v_e) <= j_max * eps**2 / 2 * (1 + 1e-6)
        assert abs(a_e) <= j_max * eps * (1 + 1e-6)


@pytest.mark.parametrize("name", CASES)
def test_integrals_consistent(name):
    L, v_max, a_max, j_max, _ = CASES[name]
    dut = SmoothTrapezoid(L, v_max, a_max, j_max)
    t = np.linspace(0.0, dut.duration, 20001)
    s, v, a = np.array([dut.eval(ti) for ti in t]).T
    dt = t[1] - t[0]
    v_int = np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * dt)])
    s_int = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)])
    # Trapezoid-rule error bounds: s_ddot is piecewise linear with at most 8
    # kinks of slope change <= 2 j_max (each costs <= j_max dt^2 / 4); s_dot
    # has |d^2/dt^2 s_dot| <= j_max (error <= T dt^2 j_max / 12).
    assert np.max(np.abs(v_int - v)) <= 2 * j_max * dt**2 + 1e-12 * v_max
    assert np.max(np.abs(s_int - s)) <= 1.01 * dut.duration * dt**2 * j_max / 12 + (
        1e-12 * L
    )
    assert np.max(np.abs(v_int - v)) <= 1e-3 * v.max()  # (the bound is small)
    assert s[-1] == L


@pytest.mark.parametrize("name", ["long", "paper"])
def test_long_segment_duration_closed_form(name):
    L, v, a, j, _ = CASES[name]
    assert math.isclose(
        SmoothTrapezoid(L, v, a, j).duration, L / v + v / a + a / j, rel_tol=1e-12
    )


def test_short_segment_durations_closed_form():
    # Neither limit reached: 4 jerk ramps of T_j with L = 2 j T_j^3.
    L, j = 0.005, 10.0
    T_j = (L / (2 * j)) ** (1 / 3)
    assert math.isclose(SmoothTrapezoid(L, 0.5, 1.0, j).duration, 4 * T_j)
    # a_max reached, v_max not: v_p^2 / a + v_p a / j = L, T = 2 (v_p / a + a / j).
    L, a = 0.2, 1.0
    v_p = max(np.roots([1 / a, a / j, -L]).real)
    dut = SmoothTrapezoid(L, 0.5, a, j)
    assert math.isclose(dut.duration, 2 * (v_p / a + a / j))
    assert math.isclose(dut.peak_velocity, v_p)


def test_zero_length():
    dut = SmoothTrapezoid(0.0, 0.1, 0.1, 1.0)
    assert dut.duration == 0.0
    assert dut.eval(0.0) == dut.eval(1.0) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(length=-1.0), "length"),
        (dict(length=math.nan), "length"),
        (dict(v_max=0.0), "v_max"),
        (dict(a_max=-0.1), "a_max"),
        (dict(j_max=math.inf), "j_max"),
    ],
)
def test_invalid_arguments(kwargs, name):
    args = dict(length=1.0, v_max=0.1, a_max=0.1, j_max=1.0) | kwargs
    with pytest.raises(ValueError, match=name):
        SmoothTrapezoid(**args)


@settings(max_examples=80, deadline=None)
@given(
    L=st.one_of(st.just(0.0), st.floats(1e-9, 5.0)),
    v_max=st.floats(1e-3, 2.0),
    a_max=st.floats(1e-3, 10.0),
    j_max=st.floats(1e-2, 100.0),
)
def test_property_random_limits(L, v_max, a_max, j_max):
    dut = SmoothTrapezoid(L, v_max, a_max, j_max)
    assert math.isfinite(dut.duration) and dut.duration >= L / v_max
    if L == 0.0:
        assert dut.duration == 0.0
        return
    t, s, v, a = _dense(dut, n=2001)
    dt = t[1] - t[0]
    assert np.all(np.isfinite(s) & np.isfinite(v) & np.isfinite(a))
    assert np.all(v <= v_max * (1 + RTOL)) and np.all(v >= 0.0)
    assert np.all(np.abs(a) <= a_max * (1 + RTOL))
    assert np.all(np.abs(np.diff(a)) <= j_max * dt * (1 + 1e-6) + 1e-15)
    assert np.all(np.diff(s) >= -1e-12 * L)
    assert s[0] == 0.0 and s[-1] == L


# A path like the paper's: v_max 0.015 m/s, a_max 0.1 m/s^2 (j_max chosen).
POINTS = np.array(
    [[0.40, -0.20, 0.50], [0.40, 0.00, 0.50], [0.40, 0.00, 0.47], [0.45, 0.03, 0.47]]
)
V_MAX = [0.015, 0.02, 0.015]
A_MAX, J_MAX = 0.1, 1.0
DWELL = [0.5, 1.0, 0.0, 0.25]


def _paper_path():
    return PathTrajectory(POINTS, V_MAX, A_MAX, J_MAX, DWELL)


def test_path_duration_is_sum():
    dut = _paper_path()
    lengths = np.linalg.norm(np.diff(POINTS, axis=0), axis=1)
    # All segments reach v_max and a_max: the closed form applies.
    motions = [
        L / v + v / A_MAX + A_MAX / J_MAX for L, v in zip(lengths, V_MAX, strict=True)
    ]
    assert math.isclose(dut.duration, sum(DWELL) + sum(motions), rel_tol=1e-12)
    starts = np.cumsum(DWELL[:-1]) + np.concatenate([[0.0], np.cumsum(motions[:-1])])
    np.testing.assert_allclose(dut.segment_start_times, starts, rtol=1e-12)


def test_path_passes_points_at_rest_and_dwells():
    dut = _paper_path()
    for k, point in enumerate(POINTS):
        t_arrive = dut.arrival_times[k]
        for t in np.linspace(t_arrive, t_arrive + DWELL[k], 5):
            r, v, a = dut.eval(t)
            np.testing.assert_allclose(r, point, atol=1e-12)
            np.testing.assert_array_equal(v, np.zeros(3))
            np.testing.assert_array_equal(a, np.zeros(3))
    for t in (-1.0, dut.duration + 1.0):
        r, v, _ = dut.eval(t)
        np.testing.assert_array_equal(r, POINTS[0] if t < 0 else POINTS[-1])
        np.testing.assert_array_equal(v, np.zeros(3))
    # Between points it moves (so the dwells above are not trivially true).
    k_mid = 0.5 * (dut.segment_start_times[1] + dut.arrival_times[2])
    assert np.linalg.norm(dut.eval(k_mid)[1]) > 0.01


def test_path_stays_on_segment_lines():
    dut = _paper_path()
    for k in range(len(POINTS) - 1):
        p0, p1 = POINTS[k], POINTS[k + 1]
        L = np.linalg.norm(p1 - p0)
        u = (p1 - p0) / L
        ts = np.linspace(dut.segment_start_times[k], dut.arrival_times[k + 1], 101)
        for t in ts:
            r, v, a = dut.eval(t)
            d = r - p0
            along = d @ u
            assert -1e-12 <= along <= L + 1e-12
            np.testing.assert_allclose(d, along * u, atol=1e-12)
            np.testing.assert_allclose(v, (v @ u) * u, atol=1e-12)
            np.testing.assert_allclose(a, (a @ u) * u, atol=1e-12)
            assert v @ u >= 0.0 and np.linalg.norm(v) <= V_MAX[k] * (1 + RTOL)
            assert np.linalg.norm(a) <= A_MAX * (1 + RTOL)


def test_segment_at_convention():
    dut = _paper_path()
    starts, arrive = dut.segment_start_times, dut.arrival_times
    assert dut.segment_at(-1.0) == 0
    assert dut.segment_at(0.25) == 0  # initial dwell: the first segment
    assert dut.segment_at(starts[0]) == 0
    assert dut.segment_at(arrive[1] + 0.5) == 0  # dwelling at point 1
    assert dut.segment_at(starts[1]) == 1
    assert dut.segment_at(starts[2]) == 2  # dwell at point 2 is 0 s
    assert dut.segment_at(arrive[3] + 0.1) == 2
    assert dut.segment_at(dut.duration + 10.0) == 2


def test_path_zero_length_segment_and_scalar_v_max():
    points = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])
    dut = PathTrajectory(points, 0.015, A_MAX, J_MAX, [0.0, 0.2, 0.0])
    assert dut.segments[0].duration == 0.0
    assert dut.segment_start_times == [0.0, 0.2]
    r, v, _ = dut.eval(0.1)
    np.testing.assert_array_equal(r, points[1])
    np.testing.assert_array_equal(v, np.zeros(3))
    np.testing.assert_allclose(dut.eval(dut.duration)[0], points[2], atol=1e-15)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(points=np.zeros((1, 3))), "points"),
        (dict(points=np.zeros((3, 2))), "points"),
        (dict(v_max=[0.1]), "v_max"),
        (dict(v_max=[0.1, -0.1]), "v_max"),
        (dict(a_max=0.0), "a_max"),
        (dict(j_max=-1.0), "j_max"),
        (dict(dwell_s=[0.0, 0.0]), "dwell_s"),
        (dict(dwell_s=[0.0, -1.0, 0.0]), "dwell_s"),
    ],
)
def test_path_invalid_arguments(kwargs, name):
    args = (
        dict(
            points=np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]], float),
            v_max=[0.1, 0.1],
            a_max=0.1,
            j_max=1.0,
            dwell_s=[0.0, 0.0, 0.0],
        )
        | kwargs
    )
    with pytest.raises(ValueError, match=name):
        PathTrajectory(**args)


RATE_HZ = 500.0
PERIOD = 1.0 / RATE_HZ


def _short_path():
    # Short moves so the simulation stays quick; a 0.1 s start dwell.
    points = np.array([[0.4, -0.2, 0.5], [0.4, -0.19, 0.5], [0.41, -0.19, 0.49]])
    return PathTrajectory(points, [0.015, 0.015], A_MAX, 2.0, [0.1, 0.05, 0.0])


def _outputs(dut, context):
    return [dut.GetOutputPort(n).Eval(context) for n in ("r_d", "r_d_dot", "r_d_ddot")]


def _assert_sample(dut, context, path, t_sample):
    expected = path.eval(t_sample)
    for got, want in zip(_outputs(dut, context), expected, strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    segment = dut.GetOutputPort("segment").Eval(context)
    np.testing.assert_array_equal(segment, [path.segment_at(t_sample)])


def test_generator_ports():
    path = _short_path()
    dut = TrajectoryGenerator(path, RATE_HZ)
    assert dut.path() is path
    assert dut.num_input_ports() == 0
    sizes = {"r_d": 3, "r_d_dot": 3, "r_d_ddot": 3, "segment": 1}
    for name, size in sizes.items():
        assert dut.GetOutputPort(name).size() == size
    with pytest.raises(ValueError, match="rate_hz"):
        TrajectoryGenerator(path, 0.0)


def test_generator_zero_order_hold_in_simulation():
    path = _short_path()
    builder = DiagramBuilder()
    dut = builder.AddSystem(TrajectoryGenerator(path, RATE_HZ))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    context = dut.GetMyContextFromRoot(root)
    simulator.Initialize()
    _assert_sample(dut, context, path, 0.0)
    np.testing.assert_allclose(_outputs(dut, context)[0], path.points[0])

    # Sample indices inside the jerk, constant-acceleration, cruise and
    # deceleration phases, the dwell at point 1, and segment 1.
    seg0 = path.segments[0]
    t0 = path.segment_start_times[0]
    phase_times = [
        t0 + 0.5 * seg0.jerk_time,
        t0 + seg0.jerk_time + 0.5 * (seg0.accel_time - 2 * seg0.jerk_time),
        t0 + seg0.accel_time + 0.5 * seg0.cruise_time,
        path.arrival_times[1] - 0.5 * seg0.jerk_time,
        path.arrival_times[1] + 0.02,
        0.5 * (path.segment_start_times[1] + path.arrival_times[2]),
    ]
    moving = 0
    for t_phase in phase_times:
        k = int(round(t_phase / PERIOD))
        # Right after AdvanceTo(t_k) the update at t_k is still pending: the
        # outputs hold the sample of t_k-1 ...
        simulator.AdvanceTo(k * PERIOD)
        _assert_sample(dut, context, path, (k - 1) * PERIOD)
        # ... and over (t_k, t_k+1] they hold the sample of t_k.
        simulator.AdvanceTo((k + 0.5) * PERIOD)
        _assert_sample(dut, context, path, k * PERIOD)
        moving += np.linalg.norm(path.eval(k * PERIOD)[1]) > 0
    assert moving == 5  # the checks saw a moving trajectory
    assert dut.GetOutputPort("segment").Eval(context)[0] == 1.0


def test_generator_initializes_from_context_time():
    # The initialization event samples the path at the context's start time,
    # not at t = 0 (which the default state holds).
    path = _short_path()
    dut = TrajectoryGenerator(path, RATE_HZ)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    _assert_sample(dut, context, path, 0.0)  # default state
    t_start = path.segment_start_times[0] + 0.3
    context.SetTime(t_start)
    simulator.Initialize()
    _assert_sample(dut, context, path, t_start)
    assert np.linalg.norm(_outputs(dut, context)[1]) > 0


# --- The speed limit (the approach schedule's) and the approach's depth ----------


def test_rate_limit_and_the_capped_clock():
    from grinding.control.trajectory import HoldClock, RateLimit

    assert RateLimit(0.002, 0.015) == pytest.approx(0.002 / 0.015)
    assert RateLimit(math.inf, 0.015) == math.inf and RateLimit(0.002, 0.0) == math.inf
    assert RateLimit(0.0, 0.015) == 0.0 and RateLimit(math.nan, 0.015) == 0.0
    # The cap acts at once (no ramp), and the clock advances by the capped rate.
    tau, s, s_dot = HoldClock(1.0, 1.0, 0.01, False, 0.2, 1.0, 0.25)
    assert s == 0.25 and tau == pytest.approx(1.0 + 0.5 * (1.0 + 0.25) * 0.01)
    assert s_dot == pytest.approx(-75.0)
    # Lifted, the rate ramps back to its target as after a hold.
    tau, s, _ = HoldClock(tau, s, 0.01, False, 0.2, 1.0, math.inf)
    assert s == pytest.approx(0.25 + 0.01 / 0.2)


def test_generator_keeps_the_path_within_the_speed_limit():
    path = PathTrajectory(np.array([[0.0, 0, 0], [0.1, 0, 0]]), 0.015, 0.1, 1.0)
    dut = TrajectoryGenerator(path, 500.0, limit_input=True)
    context = dut.CreateDefaultContext()
    limit = 0.004
    dut.GetInputPort("speed_limit").FixValue(context, [limit])
    simulator = Simulator(dut, context)
    speeds, positions = [], []
    for k in range(1, 1500):
        simulator.AdvanceTo(k * 0.002 + 1e-6)
        speeds.append(np.linalg.norm(dut.GetOutputPort("r_d_dot").Eval(context)))
        positions.append(dut.GetOutputPort("r_d").Eval(context)[0])
    assert max(speeds) <= limit + 1e-12
    # Capped over most of the move, it advances at the limit: 3 s at 4 mm/s.
    assert positions[-1] == pytest.approx(limit * 1499 * 0.002, rel=0.05)
    # r_d_dot is the rate of r_d (the clock is consistent).
    np.testing.assert_allclose(np.gradient(positions, 0.002)[50:-50],
                               np.array(speeds)[50:-50], rtol=1e-3, atol=1e-6)
    # Unconnected, the path as planned.
    free = TrajectoryGenerator(path, 500.0, limit_input=True)
    fctx = free.CreateDefaultContext()
    Simulator(free, fctx).AdvanceTo(2.0)
    assert np.allclose(free.GetOutputPort("r_d").Eval(fctx), path.eval(2.0 - 0.002)[0])


def test_the_approach_reaches_the_wall_at_its_speed():
    from conftest import quiet_scenario
    from grinding.control.trajectory import ApproachDepth, BrakingDistance, MakePath
    from grinding.model.cell_model import WallFacePose, WristToDiscFace

    for speed, deeper in ((0.015, False), (0.1, True)):
        s = quiet_scenario(f"task.approach_speed_m_per_s={speed}", name="Short")
        depth = ApproachDepth(s.task)
        assert depth == pytest.approx(max(s.task.approach_overtravel_m,
                                          BrakingDistance(speed, 0.1, 1.0) + 0.002))
        assert (depth > s.task.approach_overtravel_m) == deeper
        # Along the approach, the disc's distance to the wall face and the path's speed:
        # at the face the path still moves at the approach speed.
        path = MakePath(s)
        X_WP = WallFacePose(s.wall)
        n_W, L = X_WP.rotation().matrix()[:, 2], WristToDiscFace(s)
        t = np.linspace(0.0, path.arrival_times[1], 20001)
        samples = [path.eval(x) for x in t]
        height = np.array([(r - L * n_W - X_WP.translation()) @ n_W for r, _, _ in samples])
        at_face = int(np.argmax(height <= 0.0))
        assert np.linalg.norm(samples[at_face][1]) == pytest.approx(speed, rel=1e-3)
        assert height[-1] == pytest.approx(-depth, abs=1e-9)
