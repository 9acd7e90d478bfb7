"""The desired path r_d(t), r_d_dot(t), r_d_ddot(t) of paper Eq. (8).

The paper feeds its position loop (Eq. 8) with "a trapezoidal trajectory
generator with continuous acceleration" (Khalil & Dombre 2004), updated at
500 Hz, with v_max = 0.015 m/s and a_max = 0.1 m/s^2. A trapezoidal velocity
profile whose acceleration never steps is the jerk-limited ("S-curve")
profile: the acceleration ramps with jerk +-j_max, so a rest-to-rest move has
up to seven phases

    +j | 0 (a = a_max) | -j | cruise (v = v_max) | -j | 0 (a = -a_max) | +j

and short moves drop the cruise and/or the constant-acceleration phases,
lowering the peak speed (and then the peak acceleration) so that the move
still starts and ends at rest with a continuous acceleration.

Layers:

* :class:`SmoothTrapezoid`: the 1-D profile s(t) over a distance L (numpy
  only, closed form per phase);
* :class:`PathTrajectory`: a multi-segment straight-line path in 3-D, each
  segment rest-to-rest with its own SmoothTrapezoid, with dwells at the
  waypoints;
* :class:`TrajectoryGenerator`: the Drake block that samples a
  PathTrajectory at the generator's rate (zero-order hold in discrete state).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import LeafSystem

from grinding.config import PathWaypoints, Scenario, ScenarioError
from grinding.framework.callback_times import Timed
from grinding.model.arm_model import ArmModel
from grinding.model.cell_model import WallFacePose, WristToDiscFace


def _CheckPositive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return value


class SmoothTrapezoid:
    """Rest-to-rest jerk-limited trapezoidal profile over a distance L.

    The acceleration half of the move lasts ``accel_time`` T_a; it is a jerk
    ramp of ``jerk_time`` T_j (jerk +j_max), a constant-acceleration phase of
    T_a - 2 T_j at ``peak_acceleration`` a_p, and a jerk ramp down (-j_max),
    reaching ``peak_velocity`` v_p. A cruise of ``cruise_time`` T_v at v_p
    follows, and the deceleration mirrors the acceleration, so the profile is
    point-symmetric about t = T/2: s(T - t) = L - s(t).

    Peak selection (closed form, no iteration). The distance covered by the
    acceleration and deceleration halves together, when they reach speed v, is

        D(v) = v T_a(v),  T_a(v) = v / a_max + a_max / j_max  if v >= a_max^2/j_max
                          T_a(v) = 2 sqrt(v / j_max)           otherwise,

    which increases with v. If D(v_max) <= L then v_p = v_max (with
    a_p = min(a_max, sqrt(v_max j_max))) and T_v = (L - D(v_max)) / v_max.
    Otherwise there is no cruise and v_p solves D(v_p) = L:

    * L >= 2 a_max^3 / j_max^2 (a_max is still reached):
      v_p^2 + (a_max^2 / j_max) v_p - a_max L = 0, the positive root;
    * shorter: a_p = sqrt(v_p j_max) < a_max and v_p = (j_max L^2 / 4)^(1/3).

    The duration is T = 2 T_a + T_v; when v_max and a_max are both reached,
    T = L / v_max + v_max / a_max + a_max / j_max.

    Attributes:
        length: L [m] (or [rad]; any unit consistent with the limits).
        v_max, a_max, j_max: The limits [m/s, m/s^2, m/s^3].
        peak_velocity: v_p <= v_max actually reached [m/s].
        peak_acceleration: a_p <= a_max actually reached [m/s^2].
        jerk_time: T_j, duration of each jerk ramp [s].
        accel_time: T_a, duration of the acceleration (and deceleration) [s].
        cruise_time: T_v, duration of the constant-speed phase [s].
        duration: T, total duration of the move [s]; 0 when L = 0.
    """

    def __init__(self, length: float, v_max: float, a_max: float, j_max: float):
        """Builds the profile.

        Args:
            length: Distance L to travel, >= 0.
            v_max: Speed limit, > 0.
            a_max: Acceleration limit, > 0.
            j_max: Jerk limit, > 0.

        Raises:
            ValueError: An argument is out of range (the message names it).
        """
        L = float(length)
        if not (math.isfinite(L) and L >= 0.0):
            raise ValueError(f"length must be finite and >= 0, got {length!r}")
        v = _CheckPositive("v_max", v_max)
        a = _CheckPositive("a_max", a_max)
        j = _CheckPositive("j_max", j_max)
        self.length = L
        self.v_max, self.a_max, self.j_max = v, a, j

        if L == 0.0:
            v_p = a_p = T_j = T_a = T_v = 0.0
        else:
            if _AccelTime(v, a, j) * v <= L:
                v_p = v
            elif L >= 2.0 * a**3 / j**2:
                b = a * a / j
                v_p = 2.0 * a * L / (b + math.sqrt(b * b + 4.0 * a * L))
            else:
                v_p = (j * L * L / 4.0) ** (1.0 / 3.0)
            if v_p * j >= a * a:
                a_p = a
                T_j = a / j
            else:
                a_p = math.sqrt(v_p * j)
                T_j = a_p / j
            T_a = max(v_p / a_p + T_j, 2.0 * T_j)
            T_v = max(0.0, L / v_p - T_a)
        self.peak_velocity = v_p
        self.peak_acceleration = a_p
        self.jerk_time = T_j
        self.accel_time = T_a
        self.cruise_time = T_v
        self.duration = 2.0 * T_a + T_v

        # States at the ends of the first three phases (closed form).
        T_ca = T_a - 2.0 * T_j
        self._t1, self._t2 = T_j, T_j + T_ca
        self._v1 = 0.5 * j * T_j**2
        self._s1 = j * T_j**3 / 6.0
        self._v2 = self._v1 + a_p * T_ca
        self._s2 = self._s1 + self._v1 * T_ca + 0.5 * a_p * T_ca**2
        self._s3 = 0.5 * v_p * T_a  # (accel phase is symmetric about v_p / 2)

    def eval(self, t: float) -> tuple[float, float, float]:
        """The profile at time t (clamped outside [0, duration]).

        Args:
            t: Time since the start of the move [s].

        Returns:
            (s, s_dot, s_ddot): position [m], speed [m/s], acceleration
            [m/s^2]; (0, 0, 0) for t <= 0 and (L, 0, 0) for t >= duration.
        """
        t = float(t)
        T = self.duration
        if t <= 0.0 or T == 0.0:
            return 0.0, 0.0, 0.0
        if t >= T:
            return self.length, 0.0, 0.0
        if t <= 0.5 * T:
            return self._FirstHalf(t)
        s, v, a = self._FirstHalf(T - t)
        return self.length - s, v, -a

    def _FirstHalf(self, t: float) -> tuple[float, float, float]:
        j, a_p, v_p = self.j_max, self.peak_acceleration, self.peak_velocity
        if t <= self._t1:  # jerk +j
            return j * t**3 / 6.0, 0.5 * j * t * t, j * t
        if t <= self._t2:  # constant acceleration a_p
            tau = t - self._t1
            return (
                self._s1 + self._v1 * tau + 0.5 * a_p * tau * tau,
                self._v1 + a_p * tau,
                a_p,
            )
        if t <= self.accel_time:  # jerk -j
            tau = t - self._t2
            return (
                self._s2 + self._v2 * tau + 0.5 * a_p * tau * tau - j * tau**3 / 6.0,
                self._v2 + a_p * tau - 0.5 * j * tau * tau,
                a_p - j * tau,
            )
        tau = t - self.accel_time  # cruise at v_p
        return self._s3 + v_p * tau, v_p, 0.0


def _AccelTime(v: float, a: float, j: float) -> float:
    """T_a(v): time to go from rest to speed v under limits a, j (no overshoot)."""
    if v * j >= a * a:
        return v / a + a / j
    return 2.0 * math.sqrt(v / j)


class PathTrajectory:
    """A multi-segment straight-line path, rest-to-rest on each segment.

    Timeline: dwell at point 0 for ``dwell_s[0]``, move to point 1 (a
    :class:`SmoothTrapezoid` along the line, at most ``v_max[0]``), dwell at
    point 1 for ``dwell_s[1]``, ..., move to point N-1, dwell there for
    ``dwell_s[N-1]``. Before t = 0 the path is at point 0, after ``duration``
    at point N-1, both at rest.

    Segment index convention (``segment_at``): segment k is the move from
    point k to point k+1. ``segment_at(t)`` returns the last segment whose
    motion has started at or before t, i.e. k while moving from point k to
    k+1 and while dwelling at point k+1 afterwards; during the initial dwell
    (and before t = 0) it returns 0. It is always a valid segment index in
    [0, N-2].

    Attributes:
        points: (N, 3) waypoints [m].
        segments: The N-1 SmoothTrapezoid profiles (one per segment).
        segment_start_times: N-1 times [s] at which each segment's motion
            starts (after the dwell at its first point).
        arrival_times: N times [s] at which each point is reached (the
            dwell there starts); arrival_times[0] = 0.
        duration: Total duration [s], the sum of dwells and motions.
    """

    def __init__(
        self,
        points: np.ndarray,
        v_max: float | Sequence[float],
        a_max: float,
        j_max: float,
        dwell_s: Sequence[float] | None = None,
    ):
        """Builds the path.

        Args:
            points: (N, 3) waypoints [m], N >= 2. Consecutive equal points make
                a zero-length segment (duration 0).
            v_max: Speed limit per segment [m/s], N-1 values > 0 (a scalar is
                applied to every segment).
            a_max: Acceleration limit [m/s^2], > 0.
            j_max: Jerk limit [m/s^3], > 0.
            dwell_s: Pause at each point after arriving there [s], N values
                >= 0; the first is the pause at the start. None: no pauses.

        Raises:
            ValueError: An argument has the wrong shape or range (the message
                names it).
        """
        P = np.array(points, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 2:
            raise ValueError(f"points must be an (N, 3) array, N >= 2; got {P.shape}")
        if not np.all(np.isfinite(P)):
            raise ValueError("points must be finite")
        n = P.shape[0]
        v = np.asarray(v_max, dtype=float)
        if v.ndim == 0:
            v = np.full(n - 1, v.item())
        if v.shape != (n - 1,):
            raise ValueError(f"v_max needs {n - 1} values (one per segment)")
        dwell = np.zeros(n) if dwell_s is None else np.asarray(dwell_s, dtype=float)
        if dwell.shape != (n,):
            raise ValueError(f"dwell_s needs {n} values (one per point)")
        if not np.all(np.isfinite(dwell) & (dwell >= 0.0)):
            raise ValueError("dwell_s must be finite and >= 0")

        self.points = P
        self.dwell_s = [float(d) for d in dwell]
        self.segments: list[SmoothTrapezoid] = []
        self._directions: list[np.ndarray] = []
        for k in range(n - 1):
            delta = P[k + 1] - P[k]
            L = float(np.linalg.norm(delta))
            try:
                self.segments.append(SmoothTrapezoid(L, v[k], a_max, j_max))
            except ValueError as e:
                raise ValueError(f"segment {k}: {e}") from None
            self._directions.append(delta / L if L > 0.0 else np.zeros(3))

        self.arrival_times = [0.0]
        self.segment_start_times = []
        t = 0.0
        for k, seg in enumerate(self.segments):
            t += self.dwell_s[k]
            self.segment_start_times.append(t)
            t += seg.duration
            self.arrival_times.append(t)
        self.duration = t + self.dwell_s[-1]

    def segment_at(self, t: float) -> int:
        """Index of the segment at time t (see the class docstring).

        Args:
            t: Time [s].

        Returns:
            k in [0, N-2]: the last segment whose motion started at or before
            t (0 before the first segment starts).
        """
        k = bisect.bisect_right(self.segment_start_times, float(t)) - 1
        return min(max(k, 0), len(self.segments) - 1)

    def eval(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The desired position, velocity and acceleration at time t.

        Args:
            t: Time [s] (clamped to [0, duration]).

        Returns:
            (r_d, r_d_dot, r_d_ddot), each a 3-vector [m, m/s, m/s^2].
        """
        t = float(t)
        k = self.segment_at(t)
        zero = np.zeros(3)
        if t < self.segment_start_times[k]:  # initial dwell (or t < 0)
            return self.points[0].copy(), zero, zero.copy()
        if t >= self.arrival_times[k + 1]:  # dwelling at point k+1 (or done)
            return self.points[k + 1].copy(), zero, zero.copy()
        s, s_dot, s_ddot = self.segments[k].eval(t - self.segment_start_times[k])
        u = self._directions[k]
        return self.points[k] + s * u, s_dot * u, s_ddot * u


class TrajectoryGenerator(LeafSystem):
    """Samples a PathTrajectory at the generator's rate (paper Eq. 8 inputs).

    The discrete state holds the last sample [r_d, r_d_dot, r_d_ddot,
    segment] (four state groups, one per output port). A periodic discrete
    update at every multiple of 1 / rate_hz, and an initialization update,
    set it to ``path.eval(t)`` and ``path.segment_at(t)`` at the update's
    context time t. The outputs are a zero-order hold of the trajectory at
    the block rate (500 Hz in the paper): in Drake an update at
    t_k = k / rate_hz computes the new state from the context at t_k, and that
    state holds over (t_k, t_k+1]. The Simulator handles the update at t_k at
    the start of the step that leaves t_k, so right after ``AdvanceTo(t_k)``
    (k >= 1) the outputs still read the sample of t_k-1, and anywhere in
    (t_k, t_k+1] the sample of t_k. After ``Simulator.Initialize()`` they read
    the sample at t = 0; the default state is that sample too, so a context
    that is never initialized reads the start of the path.

    Optional ``hold`` input (1; declared with ``hold_input=True``): when
    connected, the path runs on its own clock tau instead of t: tau advances
    at a rate s in [0, 1], and s ramps (linearly, over ``hold_ramp_s``) to 0
    while hold > 0.5 and back to 1 otherwise, so the reference slows to a
    stop and restarts with no step in velocity: r_d = r(tau), r_d_dot =
    s r'(tau), r_d_ddot = s^2 r''(tau) + s' r'(tau) (e.g. the approach pauses
    while the camera has lost the marker). A fifth state group holds [tau,
    s, t of the last update]; the initialization update sets [0, 1, t] (no
    hold at start). Undeclared or unconnected, the block samples
    path.eval(t) exactly as described above.

    Optional ``speed_scale`` input (1; declared with ``speed_input=True``,
    an addition of ours for live tuning, e.g. a slider): when connected, the
    clock's rate s ramps (at the same 1 / ``hold_ramp_s``) to the input's
    value instead of 1 (negative values count as 0: the path never runs
    backward; a non-finite value as 1), so the whole path, approach and
    strokes, runs at that fraction of its planned speed. Unconnected (the
    default), the rate's target is 1: the planned path, as above. A hold
    still ramps s to 0.

    Optional ``speed_limit`` input (1 [m/s]; declared with
    ``limit_input=True``, the approach schedule's, ours,
    grinding.control.transition.ApproachSpeedLimit): the path's speed never
    exceeds it: at each tick the clock's rate is at most the limit over the
    planned speed |r'(tau)| there (no ramp: the limit is smooth in time
    itself); +inf or unconnected: no limit. When the limit lifts, s ramps back
    to its target as after a hold.

    .. pydrake_system::

        name: TrajectoryGenerator
        input_ports:
        - hold (optional)
        - speed_scale (optional)
        - speed_limit (optional)
        output_ports:
        - r_d
        - r_d_dot
        - r_d_ddot
        - segment

    Ports (no inputs): ``r_d`` (3) [m], ``r_d_dot`` (3) [m/s], ``r_d_ddot``
    (3) [m/s^2], the desired operational position, velocity and acceleration
    of Eq. (8) in the frame of the path's points; ``segment`` (1), the index
    of ``PathTrajectory.segment_at`` as a float.
    """

    def __init__(self, path: PathTrajectory, rate_hz: float, hold_input: bool = False,
                 hold_ramp_s: float = 0.2, speed_input: bool = False,
                 limit_input: bool = False):
        """
        Args:
            path: The trajectory to sample.
            rate_hz: Update rate [Hz] (500 Hz in the paper), > 0.
            hold_input: Declare the ``hold`` input port (pausable clock).
            hold_ramp_s: Time for the clock rate s to go from 1 to 0 (or back)
                when the ``hold`` input is connected [s], > 0.
            speed_input: Declare the ``speed_scale`` input port (the clock's
                rate follows it; unconnected: 1).
            limit_input: Declare the ``speed_limit`` input port (the path's
                speed at most that; unconnected: no limit).

        Raises:
            ValueError: rate_hz or hold_ramp_s is not positive.
        """
        super().__init__()
        self._path = path
        self._period = 1.0 / _CheckPositive("rate_hz", rate_hz)
        self._hold_ramp = _CheckPositive("hold_ramp_s", hold_ramp_s)
        self._hold = self.DeclareVectorInputPort("hold", 1) if hold_input else None
        self._speed = self.DeclareVectorInputPort("speed_scale", 1) if speed_input else None
        self._limit = self.DeclareVectorInputPort("speed_limit", 1) if limit_input else None
        self._clock = (self.DeclareDiscreteState([0.0, 1.0, 0.0])
                       if hold_input or speed_input or limit_input else None)
        r0, v0, a0 = path.eval(0.0)
        self._groups = [
            self.DeclareDiscreteState(r0),
            self.DeclareDiscreteState(v0),
            self.DeclareDiscreteState(a0),
            self.DeclareDiscreteState([float(path.segment_at(0.0))]),
        ]
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, Timed(self, self._update))
        self.DeclareInitializationDiscreteUpdateEvent(Timed(self, self._initialize))
        for name, group in zip(
            ("r_d", "r_d_dot", "r_d_ddot", "segment"), self._groups, strict=True
        ):
            self.DeclareStateOutputPort(name, group)

    def path(self) -> PathTrajectory:
        """The sampled trajectory."""
        return self._path

    def period(self) -> float:
        """The update period [s]."""
        return self._period

    def _initialize(self, context, discrete_state) -> None:
        if self._clock is not None:
            discrete_state.set_value(self._clock, np.array([0.0, 1.0, context.get_time()]))
        self._sample(context.get_time(), 1.0, 0.0, discrete_state)

    def _update(self, context, discrete_state) -> None:
        t = context.get_time()
        hold = self._hold is not None and self._hold.HasValue(context)
        speed = self._speed is not None and self._speed.HasValue(context)
        limit = self._limit is not None and self._limit.HasValue(context)
        if not (hold or speed or limit):
            self._sample(t, 1.0, 0.0, discrete_state)
            return
        tau, s, t_last = context.get_discrete_state(self._clock).get_value().tolist()
        target = SpeedTarget(self._speed.Eval(context)[0]) if speed else 1.0
        s_max = math.inf
        if limit:
            # The planned speed where the clock will be (its larger at both ends of
            # the step, so the sample taken there keeps the limit).
            planned = max(float(np.linalg.norm(self._path.eval(tau)[1])),
                          float(np.linalg.norm(self._path.eval(tau + s * (t - t_last))[1])))
            s_max = RateLimit(float(self._limit.Eval(context)[0]), planned)
        tau, s, s_dot = HoldClock(tau, s, t - t_last,
                                  hold and self._hold.Eval(context)[0] > 0.5, self._hold_ramp,
                                  target, s_max)
        discrete_state.set_value(self._clock, np.array([tau, s, t]))
        self._sample(tau, s, s_dot, discrete_state)

    def _sample(self, tau: float, s: float, s_dot: float, discrete_state) -> None:
        r, v, a = self._path.eval(tau)
        if s != 1.0 or s_dot != 0.0:  # the clock slows or speeds (a hold)
            v, a = s * v, s * s * a + s_dot * v
        position, velocity, acceleration, segment = self._groups
        discrete_state.set_value(position, r)
        discrete_state.set_value(velocity, v)
        discrete_state.set_value(acceleration, a)
        discrete_state.set_value(segment, np.array([float(self._path.segment_at(tau))]))


def RateLimit(speed_limit: float, planned_speed: float) -> float:
    """The largest clock rate that keeps the path's speed within ``speed_limit``.

    The path at clock rate s moves at s |r'(tau)|, so s <= limit / |r'|;
    +inf where the path is at rest or the limit is +inf, 0 for a limit <= 0
    or NaN (stop: an unknown limit is the strictest).
    """
    if not speed_limit > 0.0:  # also NaN
        return 0.0
    if math.isinf(speed_limit) or not planned_speed > 0.0:
        return math.inf
    return speed_limit / planned_speed


def HoldClock(tau: float, s: float, dt: float, hold: bool, ramp_s: float,
              target: float = 1.0, s_max: float = math.inf) -> tuple[float, float, float]:
    """One step of a pausable path clock: tau advances at rate s, s ramps to 0 or ``target``.

    Args:
        tau: The path's time at the previous step [s].
        s: Its rate at the previous step, >= 0.
        dt: Time since the previous step [s], >= 0.
        hold: Whether to slow to a stop (s -> 0) rather than run (s -> target).
        ramp_s: Time for s to change by 1 [s] (from 1 to 0).
        target: The running rate, >= 0 (1: the planned path; the
            ``speed_scale`` input sets it).
        s_max: The rate's cap at this step, >= 0 (:func:`RateLimit`; applied
            after the ramp, at once).

    Returns:
        (tau, s, ds/dt) at this step; tau advances by the trapezoid of s.
    """
    goal = 0.0 if hold else target
    step = (1.0 / ramp_s) * dt
    if goal < s:
        s_new = max(goal, s - step)
    elif goal > s:
        s_new = min(goal, s + step)
    else:
        s_new = s
    s_new = min(s_new, s_max)
    s_dot = (s_new - s) / dt if dt > 0 else 0.0
    return tau + 0.5 * (s + s_new) * dt, s_new, s_dot


def SpeedTarget(speed_scale: float) -> float:
    """The clock's running rate from a ``speed_scale`` input: >= 0, 1 if not finite."""
    speed_scale = float(speed_scale)
    return max(0.0, speed_scale) if math.isfinite(speed_scale) else 1.0


def BrakingDistance(speed: float, a_max: float, j_max: float) -> float:
    """How far the path's smooth trapezoid travels while stopping from ``speed`` [m]."""
    profile = SmoothTrapezoid(10.0 * speed + 1.0, speed, a_max, j_max)
    return profile.peak_velocity * profile.accel_time / 2.0


# How far beyond the wall face the approach still moves at its speed [m]
# (ApproachDepth): more than the contact's compression at any force the cell
# takes (0.3 mm at 80 N on the default wall), and than the wall face's
# deviation a wall survey leaves.
APPROACH_MARGIN_M = 0.002


def ApproachDepth(task) -> float:
    """How far behind the wall face the approach, and the path, end [m].

    ``task.approach_overtravel_m``, or deeper where the approach's smooth
    trapezoid would already brake before the disc reaches the wall: the
    braking distance from ``task.approach_speed_m_per_s`` (at ``a_max``,
    ``j_max``) plus APPROACH_MARGIN_M, so the path reaches the wall at its
    approach speed (the transition, or a controller's own contact logic,
    decides where the arm stops; at the paper's 15 mm/s the braking takes
    1.9 mm and the 5 mm overtravel stands).
    """
    return max(float(task.approach_overtravel_m),
               BrakingDistance(task.approach_speed_m_per_s, task.a_max_m_per_s2,
                               task.j_max_m_per_s3) + APPROACH_MARGIN_M)


def MakePath(scenario: Scenario, model: ArmModel | None = None) -> PathTrajectory:
    """The wrist centre's path: the approach, then the grinding waypoints.

    The disc's targets are the scenario's waypoints on the wall, each
    :func:`ApproachDepth` behind the face (the force loop, not the path,
    sets the depth); the wrist centre lies ``WristToDiscFace`` in front of
    the disc, along the wall normal (the disc faces the wall).

    Args:
        scenario: The task, the wall and the start pose.
        model: The controller's arm model (default: one built here).
    """
    task = scenario.task
    X_WP = WallFacePose(scenario.wall)
    n_W = X_WP.rotation().matrix()[:, 2]
    L = WristToDiscFace(scenario)
    model = ArmModel(scenario) if model is None else model
    plant = model.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, model.q0)
    p0 = plant.CalcRelativeTransform(context, plant.world_frame(),
                                     model.handles.wrist_frame).translation()
    depth = ApproachDepth(task)
    targets = [X_WP.multiply([x, y, -depth]) + L * n_W
               for x, y in PathWaypoints(task)]
    D0 = float((X_WP.inverse().multiply(p0 - L * n_W))[2])
    if D0 <= scenario.transition.D_final_m:
        field = ("robot.initial_q_deg" if scenario.robot.initial_q_deg is not None
                 else "task.start_distance_m")
        raise ScenarioError(
            f"scenario field '{field}': the disc starts {D0 * 1000:.1f} mm from "
            "the wall; it must start in free space")
    points = np.array([p0] + targets)
    v_max = [task.approach_speed_m_per_s] + [task.v_max_m_per_s] * (len(targets) - 1)
    dwell = [0.1, task.dwell_s] + [0.0] * (len(targets) - 1)
    return PathTrajectory(points, v_max, task.a_max_m_per_s2, task.j_max_m_per_s3, dwell)


