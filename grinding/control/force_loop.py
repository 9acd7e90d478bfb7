"""The force loop (Eq. 7, 13) and the moving-average filter of the force.

Sign convention: forces along the force-controlled direction are positive
when the disc presses the wall (F_d, F_res, F_cmd), and the tool's velocity
v_n along that direction is positive toward the wall.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    DiscreteTimeDelay,
    LinearSystem,
    PassThrough,
    ZeroOrderHold,
)

from grinding.framework.callback_times import Timed
from grinding.framework.selectors import AddConcatenation, ExportLawWithMemory
from grinding.framework.tick_time import TickTime


def ForceReference(
    t: float, t_impact: float, F_final: float, w: float, F_0: float,
    t_ramp: float | None = None,
) -> float:
    """F_d(t), the desired normal force after impact (Eq. 13).

    F_d = 0 for t <= t_impact (t_impact = +inf before impact), a ramp
    F_0 + r_f (t - t_impact) for t_impact < t <= t_impact + w, and F_final
    afterwards. The paper prints r_f = F_final / w, with which F_d jumps by F_0
    at t_impact + w whenever F_0 != 0; our reading is r_f = (F_final - F_0) / w,
    so F_d is continuous after the impact (identical to the paper's when
    F_0 = 0). With w = 0 the reference steps to F_final just after t_impact.

    ``t_ramp`` (ours, ``gains.force_ramp_start: contact``): the ramp starts
    at t_ramp >= t_impact (the felt contact) instead, and F_d holds F_0 over
    (t_impact, t_ramp] (+inf: until a contact is felt). None: t_impact, the
    law as printed.

    Args:
        t: Time [s].
        t_impact: Impact time [s] (+inf before impact).
        F_final: F_final^d, the final desired force [N].
        w: Duration of the ramp [s], >= 0.
        F_0: Initial value of the ramp [N].
        t_ramp: When the ramp starts [s] (None: t_impact; earlier values count
            as t_impact).

    Returns:
        F_d [N].

    Raises:
        ValueError: t, t_impact or t_ramp is NaN, or w < 0.
    """
    t, t_impact = float(t), float(t_impact)
    if math.isnan(t):
        raise ValueError("t must not be NaN")
    if math.isnan(t_impact):
        raise ValueError("t_impact must not be NaN (use +inf before impact)")
    t_ramp = t_impact if t_ramp is None else max(float(t_ramp), t_impact)
    if math.isnan(t_ramp):
        raise ValueError("t_ramp must not be NaN (use +inf before the contact)")
    if not (w >= 0.0):
        raise ValueError(f"w must be >= 0, got {w}")
    if t <= t_impact:
        return 0.0
    if t <= t_ramp:
        return float(F_0)
    if t <= t_ramp + w:
        return F_0 + (F_final - F_0) / w * (t - t_ramp)
    return float(F_final)


def ReferenceIntegral(
    t: float, t_impact: float, F_final: float, w: float, F_0: float,
    t_ramp: float | None = None,
) -> float:
    """G(t), the integral of F_d (Eq. 13) from -inf to t [N.s], in closed form.

    Args:
        t, t_impact, F_final, w, F_0, t_ramp: as in :func:`ForceReference`.
    """
    t, t_impact = float(t), float(t_impact)
    if not t > t_impact:  # also before impact (t_impact = +inf)
        return 0.0
    t_ramp = t_impact if t_ramp is None else max(float(t_ramp), t_impact)
    if t <= t_ramp:
        return F_0 * (t - t_impact)
    held = F_0 * (t_ramp - t_impact)
    tau = t - t_ramp
    if tau <= w:
        return held + F_0 * tau + (F_final - F_0) / w * tau * tau / 2.0
    return held + w * (F_0 + F_final) / 2.0 + F_final * (tau - w)


def FilteredReference(
    t: float, t_impact: float, t_contact: float, F_final: float, w: float, F_0: float,
    window_s: float, t_ramp: float | None = None,
) -> float:
    """The reference F_d seen through the force's moving average, from contact on.

    H[F_d](t) = (G(t) - G(a)) / T with a = max(t - T, t_contact) and T the
    filter's window (n samples at the sensor's rate): the mean of F_d over
    the last T seconds, where the reference before the contact counts as
    zero (nothing can be pressed before the disc touches). It is 0 before
    t_contact. See :func:`ForceCommand` for why Eq. 7 compares the filtered
    force with this rather than with F_d.

    Args:
        t, t_impact, F_final, w, F_0, t_ramp: as in :func:`ForceReference`.
        t_contact: when the disc began to press [s] (+inf before): the felt
            contact, or with a held F_0 the touch it dates back to
            (:func:`TouchTime`).
        window_s: T [s], > 0.
    """
    if not window_s > 0.0:
        raise ValueError(f"window_s must be > 0, got {window_s}")
    t, t_contact = float(t), float(t_contact)
    if not t > t_contact:
        return 0.0
    a = max(t - window_s, t_contact)
    G = ReferenceIntegral
    return (G(t, t_impact, F_final, w, F_0, t_ramp)
            - G(a, t_impact, F_final, w, F_0, t_ramp)) / window_s


def TouchTime(t: float, F_filtered: float, F_held: float, window_s: float,
              earliest: float) -> float:
    """When a disc pressing F_held began to press, from the filtered force at t [s].

    The moving average of a force that stepped to F_held at t_0 reads
    F_held (t - t_0) / T within its window T, so t_0 = t - T F_filtered /
    F_held. When F_d holds F_0 before its ramp (``gains.force_ramp_start:
    contact``), the felt contact comes that long after the touch: the
    matched reference (:func:`FilteredReference`) counts F_d from t_0, so at
    the felt contact it equals the filtered force and the feedback starts
    without a jump. Clamped to [max(t - T, ``earliest``), t]; t itself if
    F_held <= 0.

    Args:
        t: The tick where the contact is first felt [s].
        F_filtered: The filtered normal force then [N].
        F_held: The force the disc pressed with [N] (F_0).
        window_s: T [s], > 0.
        earliest: The earliest it can be [s] (t_impact: F_0 held from then).
    """
    if not (F_held > 0.0 and math.isfinite(F_filtered)):
        return float(t)
    t_0 = t - window_s * max(F_filtered, 0.0) / F_held
    return min(float(t), max(t_0, t - window_s, float(earliest)))


def ForceCommand(
    F_d: float, F_res: float, K_PF: float, D_f: float = 0.0, v_n: float = 0.0,
    F_ref: float | None = None,
) -> float:
    """F_cmd = F_d + K_PF (F_ref - F_res) - D_f v_n (Eq. 7, read as below).

    Eq. 7 as printed is F_cmd = F_d + K_PF (F_d - F_res) (F_ref = F_d,
    D_f = 0). Two additions, each selectable:

    - Damping D_f along the force direction. Eq. 7 has none, so with a stiff
      contact the arm's momentum at touch-down turns into an impact. D_f = 0
      is the paper's law.
    - The reference the filtered force is compared with. F_res is the
      moving average of the measured force (the paper's H(n)), which lags by
      half its window (0.1 s for n = 200 at 1 kHz). Compared with F_d itself,
      every ramp of F_d looks like an error of rate x lag (8 N on the paper's
      80 N/s ramp) that K_PF turns into an overshoot, and the error builds up
      while the disc is still crossing the last millimetre to the wall. With
      F_ref = the reference through the same filter from the first felt
      contact on (:func:`FilteredReference`) the loop compares like with
      like: the error is the filtered tracking error, and it is zero before
      the disc touches.

    Args:
        F_d: Desired force [N] (Eq. 13), the feed-forward.
        F_res: Measured (filtered) reaction force [N], positive pressing.
        K_PF: Proportional force gain [-], >= 0.
        D_f: Damping along the force direction [N.s/m], >= 0.
        v_n: Tool velocity along the force direction [m/s], + toward the wall.
        F_ref: What F_res is compared with [N]; None: F_d (Eq. 7 as printed).

    Returns:
        F_cmd [N].

    Raises:
        ValueError: K_PF or D_f is negative or NaN.
    """
    if not (K_PF >= 0.0):
        raise ValueError(f"K_PF must be >= 0, got {K_PF}")
    if not (D_f >= 0.0):
        raise ValueError(f"D_f must be >= 0, got {D_f}")
    F_ref = F_d if F_ref is None else F_ref
    return float(F_d + K_PF * (F_ref - F_res) - D_f * v_n)


def MovingAverageStep(
    buffer: np.ndarray, index: int, sample
) -> tuple[np.ndarray, int, float | np.ndarray]:
    """One sample of the moving average H(n) = (sum of the last n samples) / n.

    The buffer starts as n zeros (a finite-impulse-response filter at rest:
    the run starts with the disc in free space), so over the first k < n
    samples the mean is their sum over n, rising from 0 and free of the
    noise of a short average. The mean is recomputed exactly from the buffer
    each sample (cheap for n = 200, and no running-sum drift). A sample with
    a non-finite element is skipped: the state is returned unchanged, with
    its mean.

    Args:
        buffer: Ring buffer of the last n samples, shape (n,) for scalars or
            (n, k) for vectors of size k (not modified).
        index: Slot the next sample is written to, in [0, n).
        sample: The new sample (a float, or k values).

    Returns:
        (buffer, index, mean) after the sample; the mean is a float for a
        scalar buffer, else an array of k.
    """
    buffer = np.array(buffer, dtype=float)
    n = buffer.shape[0]
    index = int(index)
    sample = np.asarray(sample, dtype=float)
    if np.all(np.isfinite(sample)):
        buffer[index] = sample
        index = (index + 1) % n
    mean = np.sum(buffer, axis=0) / n
    return buffer, index, (float(mean) if buffer.ndim == 1 else mean)


class MovingAverageFilter(Diagram):
    """The paper's moving-average filter H(n) of the measured force, in Drake's C++ blocks.

    ``size`` > 1 filters a vector element by element (the ports then have
    that size), e.g. the wall's force in W.

    The output at a sample tick t_k (1 / ``rate_hz``, offset 0) is the mean
    of the sample at t_k itself and the n - 1 before (MovingAverageStep: n
    = 200 at the sensor's 1000 Hz in the paper): the tick's sample reaches
    it at once, no period is added. (Read between two ticks, it answers the
    input of that moment as the next tick would; the controller reads it at
    the ticks.) The filter
    starts at rest (n zeros), so over the first k < n samples the output is
    their sum over n. For a ramp input the output lags by (n - 1) / 2
    samples.

    An FIR as Drake's C++ blocks, no Python callback: a DiscreteTimeDelay
    (a ZeroOrderHold for n = 2) gives u_{k-n+1}, and a discrete LinearSystem
    keeps the sum S_k of the
    n - 1 samples before t_k, S_{k+1} = S_k + u_k - u_{k-n+1}, with the
    output y_k = (S_k + u_k) / n (a feed-through). The running sum's
    rounding drifts by about machine epsilon per sample (1e-12 N over a
    run's 30000 samples). Its input must be finite (a NaN would stay in the
    sum): the controller filters the guarded wall force
    (``grinding.control.force_sensing.WallForceEstimate``).

    .. pydrake_system::

        name: MovingAverageFilter
        input_ports:
        - F_measured
        output_ports:
        - F_filtered
    """

    def __init__(self, n: int, rate_hz: float, size: int = 1):
        """
        Args:
            n: Number of samples averaged, >= 1.
            rate_hz: Sampling rate [Hz] (the sensor's: 1000 Hz), > 0.
            size: Size of the filtered vector, >= 1.
        """
        super().__init__()
        if int(n) != n or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n}")
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        if int(size) != size or size < 1:
            raise ValueError(f"size must be an integer >= 1, got {size}")
        n, k = int(n), int(size)
        period = 1.0 / rate_hz
        builder = DiagramBuilder()
        if n == 1:  # the mean of one sample: the sample itself
            through = builder.AddNamedSystem("sample", PassThrough(k))
            builder.ExportInput(through.get_input_port(), "F_measured")
            builder.ExportOutput(through.get_output_port(), "F_filtered")
            builder.BuildInto(self)
            return
        # The sample n - 1 ticks before: a ZeroOrderHold gives the one before
        # (k - 1), a DiscreteTimeDelay of d steps the one d + 1 before.
        delay = builder.AddNamedSystem("oldest", ZeroOrderHold(period, k) if n == 2
                                       else DiscreteTimeDelay(period, n - 2, k))
        eye = np.eye(k)
        running_sum = builder.AddNamedSystem("running_sum", LinearSystem(
            A=eye, B=np.hstack([eye, -eye]), C=eye / n, D=np.hstack([eye / n, 0.0 * eye]),
            time_period=period))
        entry = builder.AddNamedSystem("sample", PassThrough(k))
        builder.Connect(entry.get_output_port(), delay.get_input_port())
        builder.Connect(AddConcatenation(builder, [entry.get_output_port(),
                                                   delay.get_output_port()],
                                         "sample_and_oldest"),
                        running_sum.get_input_port())
        builder.ExportInput(entry.get_input_port(), "F_measured")
        builder.ExportOutput(running_sum.get_output_port(), "F_filtered")
        builder.BuildInto(self)


# ForceLoopLaw's output vector: the two outputs, then what it remembers: the
# same two (held when an input is not finite), whether the touch is dated and
# when it was (TouchTime; the matched reference counts F_d from then).
_LOOP_OUTPUTS = (("F_d", 1), ("F_cmd", 1), ("memory", 4))
RAMP_STARTS = ("contact", "latch")


class ForceLoopLaw(LeafSystem):
    """ForceLoop's law: [F_d, F_cmd] and its memory at the tick, from the tick's inputs.

    One Python callback per tick. ``last`` is its own memory part at the
    previous tick (a C++ memory in :class:`ForceLoop`): the previous outputs,
    held when an input is not finite, and the dated touch. ``F_final``
    (declared with ``target_input``) and ``v_ref`` (``reference_input``): see
    :class:`ForceLoop`.

    .. pydrake_system::

        name: ForceLoopLaw
        input_ports:
        - t_impact
        - t_contact
        - F_filtered
        - v_normal
        - last
        - F_final (optional)
        - v_ref (optional)
        output_ports:
        - y
    """

    def __init__(self, F_final: float, w: float, F_0: float, K_PF: float, D_f: float,
                 rate_hz: float, window_s: float, feedback: str, approach_damping: bool,
                 target_input: bool = False, ramp_start: str = "latch",
                 reference_input: bool = False):
        super().__init__()
        self._F_final, self._w, self._F_0 = float(F_final), float(w), float(F_0)
        self._K_PF, self._D_f = float(K_PF), float(D_f)
        self._window, self._matched = float(window_s), feedback == "matched"
        self._approach_damping = bool(approach_damping)
        self._from_contact = ramp_start == "contact"
        self._rate = float(rate_hz)
        self._t_impact = self.DeclareVectorInputPort("t_impact", 1)
        self._t_contact = self.DeclareVectorInputPort("t_contact", 1)
        self._F_filtered = self.DeclareVectorInputPort("F_filtered", 1)
        self._v_normal = self.DeclareVectorInputPort("v_normal", 1)
        self._last = self.DeclareVectorInputPort("last", 4)
        self._target = self.DeclareVectorInputPort("F_final", 1) if target_input else None
        self._v_ref = self.DeclareVectorInputPort("v_ref", 1) if reference_input else None
        self.DeclareVectorOutputPort(
            "y", sum(size for _, size in _LOOP_OUTPUTS), Timed(self, self._calc),
            prerequisites_of_calc={self.all_input_ports_ticket(), self.time_ticket()})

    def _calc(self, context, out) -> None:
        last = self._last.Eval(context)
        t = TickTime(context.get_time(), self._rate)
        t_impact = float(self._t_impact.Eval(context)[0])
        t_contact = float(self._t_contact.Eval(context)[0])
        F_res = float(self._F_filtered.Eval(context)[0])
        v_n = float(self._v_normal.Eval(context)[0])
        if not (math.isfinite(F_res) and math.isfinite(v_n)):
            out.SetFromVector(np.concatenate([last[:2], last]))  # hold the previous outputs
            return
        if math.isnan(t_impact):
            t_impact = math.inf  # No impact known.
        if math.isnan(t_contact):
            t_contact = math.inf
        F_final = self._F_final
        if self._target is not None and self._target.HasValue(context):
            F_final = ForceTarget(self._target.Eval(context)[0], F_final)
        t_ramp = max(t_impact, t_contact) if self._from_contact else None
        F_d = ForceReference(t, t_impact, F_final, self._w, self._F_0, t_ramp)
        touched = t > t_contact
        dated, t_touch = 0.0, 0.0
        if touched:  # the touch the matched reference counts from, dated once
            dated, t_touch = 1.0, float(last[3])
            if last[2] < 0.5:
                t_touch = (TouchTime(t, F_res, self._F_0, self._window, t_impact)
                           if self._from_contact else t_contact)
        D_f = self._D_f if (touched or self._approach_damping) else 0.0
        v_ref = 0.0
        if (self._v_ref is not None and not touched and not t > t_impact
                and self._v_ref.HasValue(context)):
            v_ref = float(self._v_ref.Eval(context)[0])
            v_ref = v_ref if math.isfinite(v_ref) else 0.0
        if not self._matched:
            F_cmd = ForceCommand(F_d, F_res, self._K_PF, D_f, v_n - v_ref)
        elif touched:
            F_ref = FilteredReference(t, t_impact, t_touch, F_final, self._w, self._F_0,
                                      self._window, t_ramp)
            F_cmd = ForceCommand(F_d, F_res, self._K_PF, D_f, v_n, F_ref)
        else:  # No feedback before the disc touches.
            F_cmd = ForceCommand(F_d, 0.0, self._K_PF, D_f, v_n - v_ref, 0.0)
        out.SetFromVector([F_d, F_cmd, F_d, F_cmd, dated, t_touch])


def ForceTarget(value: float, F_final: float) -> float:
    """F_final from an ``F_final`` input: the value, >= 0; ``F_final`` (the
    scenario's) if it is not finite."""
    value = float(value)
    return max(0.0, value) if math.isfinite(value) else float(F_final)


class ForceLoop(Diagram):
    """The force loop: F_d (Eq. 13) and F_cmd (Eq. 7 with damping D_f).

    At each tick t_k of ``rate_hz`` (offset 0) it outputs
    F_d = ForceReference(t_k, t_impact, F_final, w, F_0) and F_cmd from
    ForceCommand with one of two feedback errors (``feedback``), both from
    the tick's inputs (no period added: the F/T sample filtered at t_k
    reaches F_cmd at t_k; evaluated between ticks, it answers the inputs of
    that moment with the last tick's time t_k):

    - "matched" (default): F_ref = FilteredReference(t_k, t_impact, t_contact,
      ..., window_s) compared with F_filtered, and no feedback before the
      first felt contact t_contact: F_cmd = F_d - D_f v_n until then.
    - "eq7": Eq. 7 as printed, F_ref = F_d, at all times: before impact
      (t_impact = +inf) F_d = 0 and F_cmd = -K_PF F_res - D_f v_n.

    F_cmd is applied through S_f, which is small far from the wall, so it only
    matters near the wall. With ``approach_damping`` (default) the damping
    -D_f v_n acts from the start: in the transition range, through S_f, it
    brakes the approach (velocity-proportional impact control, a mechanism
    of its own); without it, D_f acts from the first felt contact t_contact
    on, as a hard switch would apply it. If F_filtered or v_normal is not
    finite the tick holds the previous outputs (0 before the first tick).

    ``ramp_start`` (Eq. 13): "latch" (as printed) ramps F_d from t_impact;
    "contact" (ours) holds F_0 from t_impact and ramps from the felt contact
    t_contact (:func:`ForceReference`'s t_ramp), and the matched reference
    then counts F_d from the touch the filtered force dates back to
    (:func:`TouchTime`), so the feedback starts without a jump.

    Optional ``v_ref`` input (1 [m/s], + toward the wall; declared with
    ``reference_input=True``, the approach schedule's, ours): before
    t_impact and the felt contact, the damping acts on v_n - v_ref, the disc's
    speed relative to the path's (the position loop's, so the two agree in
    the transition's blend), not on v_n. Unconnected: v_ref = 0.

    Optional ``F_final`` input (1, [N]; declared with ``target_input=True``,
    an addition of ours for live tuning, e.g. a slider): when connected, its
    value (>= 0; a non-finite value: the constructor's) replaces
    ``F_final`` at each tick, in F_d (Eq. 13) and in the matched reference.
    A change is a step of F_final: the matched reference is F_d through the
    filter as if the new target had always held, so a step of dF reaches
    F_cmd at once, plus K_PF dF decaying over the filter's window (the
    measured force lags it). Unconnected (the default), F_final is the
    constructor's: the law above.

    One Python callback per tick (:class:`ForceLoopLaw`); what it holds (its
    previous outputs and the dated touch) is part of its output, fed back by
    a C++ memory (``ExportLawWithMemory``), and a Selector hands out F_d and
    F_cmd.

    .. pydrake_system::

        name: ForceLoop
        input_ports:
        - t_impact
        - t_contact
        - F_filtered
        - v_normal
        - F_final (optional)
        - v_ref (optional)
        output_ports:
        - F_d
        - F_cmd
    """

    FEEDBACKS = ("matched", "eq7")

    def __init__(
        self,
        F_final: float,
        w: float,
        F_0: float,
        K_PF: float,
        D_f: float,
        rate_hz: float,
        window_s: float = 0.2,
        feedback: str = "matched",
        approach_damping: bool = True,
        target_input: bool = False,
        ramp_start: str = "latch",
        reference_input: bool = False,
    ):
        """
        Args:
            F_final: F_final^d, the final desired force [N] (80 N in the paper).
            w: Duration of the force ramp [s], >= 0.
            F_0: Initial value of the ramp [N].
            K_PF: Proportional force gain [-], >= 0.
            D_f: Damping along the force direction [N.s/m], >= 0 (0: Eq. 7).
            rate_hz: Update rate [Hz] (500 Hz in the paper), > 0.
            window_s: The force filter's window [s] (n / sensor rate), > 0.
            feedback: "matched" or "eq7" (see the class doc).
            approach_damping: D_f acts before the first felt contact too
                (see the class doc); false: from t_contact on.
            target_input: Declare the ``F_final`` input port (see the class
                doc; unconnected: ``F_final``).
            ramp_start: "latch" or "contact" (see the class doc).
            reference_input: Declare the ``v_ref`` input port (see the class
                doc; unconnected: 0).
        """
        super().__init__()
        for name, value in (("F_final", F_final), ("F_0", F_0)):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        for name, value in (("w", w), ("K_PF", K_PF), ("D_f", D_f)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        for name, value in (("rate_hz", rate_hz), ("window_s", window_s)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value}")
        if feedback not in self.FEEDBACKS:
            raise ValueError(f"feedback must be one of {self.FEEDBACKS}, got '{feedback}'")
        if ramp_start not in RAMP_STARTS:
            raise ValueError(f"ramp_start must be one of {RAMP_STARTS}, got '{ramp_start}'")
        builder = DiagramBuilder()
        law = builder.AddNamedSystem("law", ForceLoopLaw(
            F_final, w, F_0, K_PF, D_f, rate_hz, window_s, feedback, approach_damping,
            target_input, ramp_start, reference_input))
        ExportLawWithMemory(builder, law, _LOOP_OUTPUTS, 1.0 / rate_hz)
        builder.BuildInto(self)
