"""The run's metrics, computed from its time-series log (see ``grinding.evaluation.figures``)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

CONTACT_THRESHOLD_N = 0.5  # raw contact force that counts as touching
# The impact's window after the first true contact [s] (ImpactMetrics): long
# enough to hold the first rebound of the arm on the wall (the contact's
# natural period is tens of milliseconds), short enough that a force ramp of
# Eq. 13 (w = 1 s) has not yet carried the force far from F_0.
IMPACT_WINDOW_S = 0.1


# The run's events (metrics.json keys [s] and what each is), as the console and
# the time plots name them; they list them in time order.
EVENTS = (
    ("impact_time_s", "t_impact: S_f reached 1 (or the contact felt)"),
    ("first_contact_time_s", "first true contact"),
    ("felt_contact_time_s", "contact felt (filtered F/T)"),
    ("ramp_start_time_s", "F_d's ramp starts"),
    ("grinding_start_s", "grinding start"),
    ("grinding_end_s", "grinding end"),
)


def EventsInOrder(metrics: Mapping) -> list[tuple[str, str, float]]:
    """The finite events of ``metrics`` as (key, label, time), in time order."""
    out = []
    for key, label in EVENTS:
        try:
            value = float(metrics.get(key, math.nan))
        except (TypeError, ValueError):
            continue
        if math.isfinite(value):
            out.append((key, label, value))
    return sorted(out, key=lambda e: e[2])


def StrictJson(value):
    """``value`` made strict-JSON-safe: NaN and inf as null (at any depth),
    numpy scalars as Python numbers."""
    if isinstance(value, dict):
        return {k: StrictJson(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [StrictJson(v) for v in value]
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def WriteStrictJson(path: Path, value, indent: int = 2) -> None:
    """Writes ``StrictJson(value)`` to ``path`` atomically (json.dumps with allow_nan=False)."""
    from grinding.config.outputs import WriteText  # the one atomic writer (grinding.config)

    WriteText(path, json.dumps(StrictJson(value), indent=indent, allow_nan=False) + "\n")


def _NanMax(x) -> float:
    x = np.asarray(x, float)
    return float(np.nanmax(x)) if x.size and np.isfinite(x).any() else math.nan


def _rms(x) -> float:
    x = np.asarray(x, float)
    return float(np.sqrt(np.mean(x**2))) if x.size else math.nan


def InsideShare(points_T: np.ndarray, radius_m: float) -> float:
    """The share of (N, 2) points within ``radius_m`` of the disc's centre; NaN rows count
    as outside (no contact). NaN for no rows."""
    points = np.asarray(points_T, float).reshape(-1, 2)
    if points.shape[0] == 0:
        return math.nan
    return float(np.mean(np.hypot(points[:, 0], points[:, 1]) <= radius_m))


def CentreOfPressure(F_W: np.ndarray, M_W: np.ndarray, n_W: np.ndarray,
                     min_normal_N: float = CONTACT_THRESHOLD_N) -> np.ndarray:
    """The centre of pressure of a contact wrench, relative to the point M is about [m].

    For the force F and its moment M about a point C on the contact plane
    (normal n), the centre of pressure is the point of that plane where the
    moment's tangential part vanishes: C + n x M / (F . n). Rows with
    F . n below ``min_normal_N`` (no contact) are NaN.

    Args:
        F_W: (N, 3) the wall's force on the disc [N].
        M_W: (N, 3) its moment about C [N.m].
        n_W: the contact plane's unit normal (the wall's).
        min_normal_N: the normal force below which there is no centre [N].

    Returns:
        (N, 3) the centre of pressure less C, in the plane [m].
    """
    F_W, M_W = np.atleast_2d(np.asarray(F_W, float)), np.atleast_2d(np.asarray(M_W, float))
    n = np.asarray(n_W, float)
    normal = F_W @ n
    cross = np.stack([n[1] * M_W[:, 2] - n[2] * M_W[:, 1], n[2] * M_W[:, 0] - n[0] * M_W[:, 2],
                      n[0] * M_W[:, 1] - n[1] * M_W[:, 0]], axis=1)
    out = np.full_like(cross, np.nan)
    ok = normal > min_normal_N
    out[ok] = cross[ok] / normal[ok, None]
    return out


def FtZeroMomentPoint(wrench_S: np.ndarray, R_WS: np.ndarray, tool_mass_kg: float,
                      p_SCm_S: np.ndarray, face_m: float,
                      min_normal_N: float = CONTACT_THRESHOLD_N) -> np.ndarray:
    """The zero-moment point on the disc face from the F/T wrench, as the paper computes it.

    The sensor reads the tool's wrench on it about S, in S: the wall's wrench
    plus the tool's weight (quasi-static), so the wall's is f = f_S - m g_S,
    tau = tau_S - p_SCm x m g_S (g_S = R_SW g). On the face plane z = d
    (the disc face T lies d along Sz; T's axes are S's), the point where the
    wall's moment has no tangential part is
    p_x = (d f_x - tau_y) / f_z, p_y = (tau_x + d f_y) / f_z.

    Args:
        wrench_S: (N, 6) [tx ty tz fx fy fz] in S [N.m, N].
        R_WS: (N, 3, 3) the sensor's orientation.
        tool_mass_kg: the mass the sensor carries.
        p_SCm_S: its centre of mass in S [m].
        face_m: d, from S to the disc face along Sz [m].
        min_normal_N: |f_z| below which there is no point [N].

    Returns:
        (N, 2) the point's (x, y) in the tool frame T [m]; NaN without contact.
    """
    w = np.atleast_2d(np.asarray(wrench_S, float))
    g_S = np.einsum("nji,j->ni", np.asarray(R_WS, float), np.array([0.0, 0.0, -9.81]))
    weight = tool_mass_kg * g_S
    f = w[:, 3:] - weight
    c = np.asarray(p_SCm_S, float)
    moment = np.stack([c[1] * weight[:, 2] - c[2] * weight[:, 1],
                       c[2] * weight[:, 0] - c[0] * weight[:, 2],
                       c[0] * weight[:, 1] - c[1] * weight[:, 0]], axis=1)
    tau = w[:, :3] - moment
    out = np.full((w.shape[0], 2), np.nan)
    ok = np.abs(f[:, 2]) > min_normal_N
    out[ok, 0] = (face_m * f[ok, 0] - tau[ok, 1]) / f[ok, 2]
    out[ok, 1] = (tau[ok, 0] + face_m * f[ok, 1]) / f[ok, 2]
    return out


def WallDistanceMetrics(log: Mapping[str, np.ndarray], transition_start_m: float,
                        first_contact_s: float) -> dict:
    """The controller's D_wall against the truth over the approach, and marker losses.

    The approach is where the true distance ``D_wall_true`` lies in [0,
    D_initial] before the first contact (the whole run if there is none).

    Args:
        log: With ``t``, ``D_wall`` and ``D_wall_true`` [m]; optional
            ``marker_lost_frames`` (a running count; 0 if absent).
        transition_start_m: D_initial [m].
        first_contact_s: Time of the first contact [s] (NaN: none).

    Returns:
        ``wall_distance_error_rms_mm``, ``wall_distance_error_max_mm`` (NaN if
        the approach has no finite sample) and ``marker_lost_frames``.
    """
    t = log["t"]
    truth = np.asarray(log.get("D_wall_true", np.full(t.size, np.nan)), float)
    approach = (truth >= 0.0) & (truth <= transition_start_m)
    if math.isfinite(first_contact_s):
        approach &= t < first_contact_s
    error = np.asarray(log["D_wall"], float)[approach] - truth[approach]
    error = error[np.isfinite(error)]
    lost = np.asarray(log.get("marker_lost_frames", [0.0]), float)
    return {
        "wall_distance_error_rms_mm": 1000 * _rms(error),
        "wall_distance_error_max_mm": 1000 * _NanMax(np.abs(error)),
        "marker_lost_frames": int(np.nanmax(lost)) if lost.size else 0,
    }


def ImpactMetrics(log: Mapping[str, np.ndarray], ramp_time_s: float,
                  initial_force_N: float = 0.0) -> dict:
    """The touch-down's impact, from the true contact force and the disc's true motion.

    With t_c the first true contact (the contact force above
    CONTACT_THRESHOLD_N) and W = IMPACT_WINDOW_S:

    - ``contact_speed_mm_s``: the disc's speed along the true wall normal
      (toward the wall, positive) at the last sample before t_c: how fast it
      arrived;
    - ``impact_excess_N``: the largest true force less F_d over [t_c, t_c + W]
      (what the wall took beyond what was asked for; negative if the force
      stayed below F_d throughout);
    - ``impact_impulse_Ns``: the integral of max(0, F - F_d) over the same
      window (trapezoidal): the excess's momentum;
    - ``touchdown_contact_losses``: how often the true force fell back to or
      below the threshold after t_c, up to t_c + ``ramp_time_s`` (bounces);
    - ``ramp_lead_s``: t_c less ``ramp_start_time_s``, the time F_d first
      rose above F_0 (``initial_force_N``, Eq. 13): positive when the force
      ramp began in free space, negative when it began after the disc touched.

    Unlike ``touchdown_peak_N`` (whose window always holds the ramp's end,
    where every force-controlled strategy reads about F_final), each of these
    sees the impact itself. All NaN (losses 0) without contact.

    Args:
        log: With ``t``, ``F_contact`` (the true normal force [N]), ``F_d``,
            ``v_true`` (N, 3) and ``n_real_W`` (the real wall's outward
            normal); without the last two, ``v`` and ``R_WP``'s normal.
        ramp_time_s: w of Eq. 13 [s].
        initial_force_N: F_0 of Eq. 13 [N].
    """
    t = np.asarray(log["t"], float)
    F = np.asarray(log["F_contact"], float)
    F_d = np.asarray(log["F_d"], float)
    touching = F > CONTACT_THRESHOLD_N
    out = {"contact_speed_mm_s": math.nan, "impact_excess_N": math.nan,
           "impact_impulse_Ns": math.nan, "touchdown_contact_losses": 0,
           "ramp_start_time_s": math.nan, "ramp_lead_s": math.nan}
    rising = np.flatnonzero(F_d > initial_force_N + 1e-9 * max(1.0, abs(initial_force_N)))
    if rising.size:
        out["ramp_start_time_s"] = float(t[rising[0]])
    if not touching.any():
        return out
    i = int(np.argmax(touching))
    t_c = float(t[i])
    v = np.asarray(log["v_true"] if "v_true" in log else log["v"], float)
    n = np.asarray(log["n_real_W"] if "n_real_W" in log else np.asarray(log["R_WP"])[:, 2],
                   float)
    out["contact_speed_mm_s"] = -1000.0 * float(v[max(i - 1, 0)] @ n)
    window = (t >= t_c) & (t <= t_c + IMPACT_WINDOW_S)
    excess = F[window] - F_d[window]
    out["impact_excess_N"] = _NanMax(excess)
    positive = np.maximum(np.nan_to_num(excess, nan=0.0), 0.0)
    out["impact_impulse_Ns"] = (float(np.sum(0.5 * (positive[1:] + positive[:-1])
                                             * np.diff(t[window])))
                                if positive.size > 1 else 0.0)
    after = (t >= t_c) & (t <= t_c + ramp_time_s)
    seen = touching[after]
    out["touchdown_contact_losses"] = int(np.count_nonzero(seen[:-1] & ~seen[1:]))
    out["ramp_lead_s"] = t_c - out["ramp_start_time_s"]
    return out


def ComputeMetrics(log: Mapping[str, np.ndarray], ramp_time_s: float,
                   grinding_start_s: float, grinding_end_s: float,
                   transition_start_m: float, initial_force_N: float = 0.0) -> dict:
    """The metrics of ``metrics.json`` (keys documented in the README).

    Windows, with t_c the first contact (true force above 0.5 N), t_i
    t_impact (the latch: S_f reaching 1, or the felt contact) and w the ramp
    time of Eq. 13; ``felt_contact_time_s`` is the first felt contact (the
    log's ``t_contact``, the filtered F/T force above the threshold):

    - the impact, [t_c, t_c + IMPACT_WINDOW_S] (:func:`ImpactMetrics`):
      ``contact_speed_mm_s``, ``impact_excess_N``, ``impact_impulse_Ns``,
      ``touchdown_contact_losses`` (up to t_c + w) and ``ramp_lead_s``;
    - touch-down, [t_c, t_i + w]: ``touchdown_peak_N`` (the largest true
      contact force: it always holds the ramp's end, so it reads about
      F_final for every force-controlled strategy and cannot show an
      impact), ``force_error_ramp_max_N`` (the largest |true force - F_d|,
      shortfall and overshoot alike); ``impact_overshoot_N`` is the largest
      true force less F_d within 0.5 s of t_c;
    - grinding, [t_i + w, end of the path]: ``force_error_true_rms_N`` /
      ``_max_N`` (true force - F_d), ``contact_force_min_grinding_N`` (the
      undershoot: the lowest true force), the centre of pressure
      (``cop_max_offset_mm``, ``cop_median_offset_mm`` off the disc's centre,
      ``zmp_inside_fraction`` from the contact
      wrench, ``zmp_ft_inside_fraction`` from the F/T wrench: the share of
      samples with the point inside the disc, no contact counting as
      outside), the path error and the wrist torques;
    - filtered, [t_i + w + 0.5 s, end]: ``force_error_rms_N`` / ``_max_N``,
      the paper's figure (the filtered force against F_d, once the 0.1 s lag
      of the moving average has passed the ramp's end).

    Args:
        log: The run's log (``t``, ``r_d``, ``p``, ``F_d``, ``F_filtered``,
            ``F_contact``, ``R_WP``, ``zmp_T``, ``disc_radius``,
            ``tau_wrist_external``, ``t_impact``, ``D_wall``; optional
            ``zmp_ft_T``).
        ramp_time_s: w of Eq. 13.
        grinding_start_s, grinding_end_s: when the path on the wall starts and
            ends.
        transition_start_m: D_initial; free space is where D_wall exceeds it.
        initial_force_N: F_0 of Eq. 13 (:func:`ImpactMetrics`' ramp start).
    """
    t = log["t"]
    F_contact = np.asarray(log["F_contact"], float)
    F_d = np.asarray(log["F_d"], float)
    touching = np.flatnonzero(F_contact > CONTACT_THRESHOLD_N)
    first_contact = float(t[touching[0]]) if touching.size else math.nan
    t_impact = float(log["t_impact"][-1]) if np.isfinite(log["t_impact"][-1]) else math.nan
    ramp_end = t_impact + ramp_time_s if math.isfinite(t_impact) else math.nan
    n_W = log["R_WP"][:, 2]
    error = log["r_d"] - log["p"]
    in_plane = error - np.outer(error @ n_W, n_W)

    t_contact = np.asarray(log.get("t_contact", [math.inf]), float)
    felt = t_contact[np.isfinite(t_contact)]
    m: dict = {"first_contact_time_s": first_contact, "impact_time_s": t_impact,
               "felt_contact_time_s": float(felt[0]) if felt.size else math.nan,
               "ramp_end_time_s": ramp_end,
               "grinding_start_s": grinding_start_s, "grinding_end_s": grinding_end_s}
    # Free space: before first contact. Inside the transition range only the
    # in-plane error counts: the transition hands the normal direction from
    # position to force control on purpose.
    before = t < first_contact if touching.size else np.ones(t.size, bool)
    far = log["D_wall"] > transition_start_m
    free_error = np.where(far, np.linalg.norm(error, axis=1), np.linalg.norm(in_plane, axis=1))
    m.update(_TouchdownMetrics(t, F_contact, F_d, first_contact, ramp_end))
    m.update(ImpactMetrics(log, ramp_time_s, initial_force_N))
    m["free_space_error_max_mm"] = 1000 * _NanMax(free_error[before])
    m["contact_force_max_N"] = _NanMax(F_contact)
    m.update(WallDistanceMetrics(log, transition_start_m, first_contact))

    start = ramp_end if math.isfinite(ramp_end) else math.inf
    grinding = (t >= start) & (t <= grinding_end_s)
    filtered = grinding & (t >= start + 0.5)
    m["grinding_samples"] = int(grinding.sum())
    if filtered.any():
        e_F = log["F_filtered"][filtered] - F_d[filtered]
        m.update({"force_error_rms_N": _rms(e_F), "force_error_max_N": _NanMax(np.abs(e_F))})
    else:
        m["force_error_rms_N"] = m["force_error_max_N"] = math.nan
    m.update(_GrindingMetrics(log, grinding, F_contact, F_d, in_plane))
    return m


def _TouchdownMetrics(t: np.ndarray, F_contact: np.ndarray, F_d: np.ndarray,
                      first_contact: float, ramp_end: float) -> dict:
    """ComputeMetrics' touch-down window, [t_c, t_i + w] (NaN without a contact):
    ``impact_overshoot_N`` (within 0.5 s of t_c), ``touchdown_peak_N`` and
    ``force_error_ramp_max_N``."""
    if math.isnan(first_contact):
        return {"impact_overshoot_N": math.nan, "touchdown_peak_N": math.nan,
                "force_error_ramp_max_N": math.nan}
    window = (t >= first_contact) & (t <= first_contact + 0.5)
    touchdown = (t >= first_contact) & (t <= (ramp_end if math.isfinite(ramp_end)
                                              else math.inf))
    return {"impact_overshoot_N": _NanMax(F_contact[window] - F_d[window]),
            "touchdown_peak_N": _NanMax(F_contact[touchdown]),
            "force_error_ramp_max_N": _NanMax(np.abs(F_contact[touchdown] - F_d[touchdown]))}


def _GrindingMetrics(log: Mapping[str, np.ndarray], grinding: np.ndarray,
                     F_contact: np.ndarray, F_d: np.ndarray, in_plane: np.ndarray) -> dict:
    """ComputeMetrics' grinding window (the samples ``grinding``; NaN, and the contact
    counted as lost, without any): the true force error, the path error, the wrist
    torques, the centre of pressure and the undershoot."""
    m: dict = {}
    radius = float(log["disc_radius"])
    if grinding.any():
        e_true = F_contact[grinding] - F_d[grinding]
        e_p = np.linalg.norm(in_plane[grinding], axis=1)
        cop = np.linalg.norm(np.asarray(log["zmp_T"], float)[grinding], axis=1)
        ft = log.get("zmp_ft_T")
        ft = (np.linalg.norm(np.asarray(ft, float)[grinding], axis=1) if ft is not None
              else np.full(cop.size, np.nan))
        m.update({
            "force_error_true_rms_N": _rms(e_true),
            "force_error_true_max_N": _NanMax(np.abs(e_true)),
            "path_error_rms_mm": 1000 * _rms(e_p), "path_error_max_mm": 1000 * _NanMax(e_p),
            "wrist_torque_max_Nm": _NanMax(np.abs(log["tau_wrist_external"][grinding])),
            "cop_max_offset_mm": 1000 * _NanMax(cop),
            "cop_median_offset_mm": (1000 * float(np.nanmedian(cop)) if np.isfinite(cop).any()
                                     else math.nan),
            # NaN (no contact) counts as outside.
            "zmp_inside_fraction": InsideShare(np.asarray(log["zmp_T"], float)[grinding],
                                               radius),
            "zmp_ft_inside_fraction": (InsideShare(np.asarray(log["zmp_ft_T"], float)[grinding],
                                                   radius) if np.isfinite(ft).any()
                                       else math.nan),
            "contact_force_min_grinding_N": float(np.min(F_contact[grinding])),
        })
        m["contact_lost_in_grinding"] = bool(m["contact_force_min_grinding_N"]
                                             <= CONTACT_THRESHOLD_N)
    else:
        for key in ("force_error_true_rms_N", "force_error_true_max_N", "path_error_rms_mm",
                    "path_error_max_mm", "wrist_torque_max_Nm", "cop_max_offset_mm",
                    "cop_median_offset_mm",
                    "zmp_inside_fraction", "zmp_ft_inside_fraction",
                    "contact_force_min_grinding_N"):
            m[key] = math.nan
        m["contact_lost_in_grinding"] = True
    return m


def SafetyMetrics(log: Mapping[str, np.ndarray]) -> dict:
    """The safety supervisor's record and the commands' health, from the log.

    Args:
        log: With ``safety_status`` (N, 6: [mode, reason, trip_time, trips,
            first_reason, first_trip_time], grinding.control.safety) and the sent
            commands ``tau_cmd``, ``q_cmd`` (N, 7); a log without them (a
            controller without a supervisor) records nothing.

    Returns:
        ``safety_stop`` (the first trip's reason, None without a trip),
        ``safety_trip_time_s``, ``safety_trips`` (each trip: reason, mode it
        led to, time), ``safety_mode_final`` and ``commands_finite`` (no NaN
        or inf in any position or torque command sent).
    """
    from grinding.control.safety import MODE_NAMES, Mode, ReasonName

    status = np.asarray(log.get("safety_status", np.zeros((0, 6))), float).reshape(-1, 6)
    trips = []
    count = 0.0
    for row in status:
        if np.isfinite(row[3]) and row[3] > count:
            count = row[3]
            trips.append({"reason": ReasonName(row[1]), "mode": MODE_NAMES[Mode(int(row[0]))],
                          "time_s": float(row[2])})
    final = status[-1] if status.size else None
    first = ReasonName(final[4]) if final is not None else None
    commands = [np.asarray(log[k], float) for k in ("tau_cmd", "q_cmd") if k in log]
    return {
        "safety_stop": first,
        "safety_trip_time_s": float(final[5]) if first is not None else math.nan,
        "safety_trips": trips,
        "safety_mode_final": MODE_NAMES[Mode(int(final[0]))] if final is not None else None,
        "commands_finite": bool(all(np.all(np.isfinite(c)) for c in commands)),
    }
