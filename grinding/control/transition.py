"""The smooth position-to-force transition (Eq. 9-12).

The paper prints

    S_f = exp(k_a D_wall)                          (9)
    S_v = 1 - S_f                                  (10)
    k_a = -log(S_f_final) / D_final + eps          (11)
    eps = D_final - D_initial                      (12)

which is ambiguous as printed: with k_a > 0 the selection S_f would grow with
the distance to the wall, and the bracketing of (11) is unclear. Our reading
(it reproduces the paper's intent, S_f = S_f_final at the start of the
transition range and S_f = 1 at its end):

    the transition range is D_wall in [D_final, D_initial], 0 <= D_final < D_initial,
    k_a = ln(S_f_final) / (D_initial - D_final)   < 0       (Eq. 11-12)
    S_f(D) = exp(k_a (D - D_final))  for D > D_final,       (Eq. 9)
    S_f(D) = 1                       for D <= D_final.

That is the paper's k_a with its sign convention made explicit: the range
length D_initial - D_final plays the paper's D_final, and the shift of the
distance by D_final plays its eps. Beyond D_initial the exponential simply
continues (below S_f_final, still continuous and monotone, tending to 0), so
no switch occurs anywhere. Hence S_f(D_initial) = S_f_final, S_f(D_final) = 1.
"""

from __future__ import annotations

import math

from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem

from grinding.framework.callback_times import Timed
from grinding.framework.selectors import ExportLawWithMemory
from grinding.framework.tick_time import TickTime


def ValidateTransition(S_f_final: float, D_final: float, D_initial: float) -> None:
    """Raises ValueError, naming the argument, unless the transition is valid.

    Args:
        S_f_final: S_f at D_initial, 0 < S_f_final < 1.
        D_final: End of the transition range [m], 0 <= D_final.
        D_initial: Start of the transition range [m], D_final < D_initial.
    """
    if not (math.isfinite(S_f_final) and 0.0 < S_f_final < 1.0):
        raise ValueError(f"S_f_final must be in (0, 1), got {S_f_final}")
    if not (math.isfinite(D_final) and D_final >= 0.0):
        raise ValueError(f"D_final must be finite and >= 0, got {D_final}")
    if not (math.isfinite(D_initial) and D_initial > D_final):
        raise ValueError(
            f"D_initial must be finite and > D_final ({D_final}), got {D_initial}"
        )


def TransitionRate(S_f_final: float, D_final: float, D_initial: float) -> float:
    """k_a [1/m] (Eq. 11-12, our reading): ln(S_f_final) / (D_initial - D_final) < 0.

    Args:
        S_f_final: S_f at D_initial, 0 < S_f_final < 1.
        D_final: End of the transition range [m].
        D_initial: Start of the transition range [m].

    Returns:
        The (negative) exponential rate of S_f in the distance.
    """
    ValidateTransition(S_f_final, D_final, D_initial)
    return math.log(S_f_final) / (D_initial - D_final)


def ForceSelection(
    D_wall: float, S_f_final: float, D_final: float, D_initial: float
) -> float:
    """S_f, the force-selection element, from the distance to the wall (Eq. 9).

    S_f = exp(k_a (D_wall - D_final)) with k_a = ln(S_f_final) / (D_initial -
    D_final) (Eq. 11-12 read as explained in the module docstring), clamped to
    1 for D_wall <= D_final. Beyond D_initial the exponential continues below
    S_f_final toward 0.

    Args:
        D_wall: Distance from the tool to the wall [m] (Eq. 9's D_wall), finite.
        S_f_final: S_f at D_initial, 0 < S_f_final < 1.
        D_final: End of the transition range [m] (S_f = 1), 0 <= D_final.
        D_initial: Start of the transition range [m] (S_f = S_f_final).

    Returns:
        S_f in (0, 1].

    Raises:
        ValueError: An argument is out of range (the message names it).
    """
    k_a = TransitionRate(S_f_final, D_final, D_initial)
    D_wall = float(D_wall)
    if not math.isfinite(D_wall):
        raise ValueError(f"D_wall must be finite, got {D_wall}")
    if D_wall <= D_final:
        return 1.0
    return math.exp(k_a * (D_wall - D_final))


def VelocitySelection(S_f: float) -> float:
    """S_v = 1 - S_f, the velocity-selection element (Eq. 10).

    Args:
        S_f: The force-selection element, in [0, 1].

    Returns:
        S_v in [0, 1].
    """
    return 1.0 - float(S_f)


# TransitionLatch's output vector: the outputs, then what it remembers (all finite:
# its memory multiplies, and the zero default is "not latched, no contact").
_OUTPUTS = (("S_f", 1), ("S_v", 1), ("t_impact", 1), ("t_contact", 1), ("memory", 5))
# The memory: [S_f, latched (0/1), t_impact (0 if not latched), contact felt (0/1),
# t_contact (0 if not felt)].
_M_S_F, _M_LATCHED, _M_T_IMPACT, _M_FELT, _M_T_CONTACT = range(5)


class TransitionLatch(LeafSystem):
    """TransitionSelector's law: its outputs at the tick, from the tick's inputs.

    One Python callback per tick. ``last`` is its own memory part at the
    previous tick (fed back by :class:`TransitionSelector`'s C++ memory).

    .. pydrake_system::

        name: TransitionLatch
        input_ports:
        - D_wall
        - F_normal
        - reset (optional)
        - last
        output_ports:
        - y
    """

    def __init__(self, S_f_final: float, D_final: float, D_initial: float,
                 contact_force_N: float, rate_hz: float, reset_input: bool,
                 contact_latch: bool = True):
        super().__init__()
        self._S_f_final = float(S_f_final)
        self._D_final = float(D_final)
        self._D_initial = float(D_initial)
        self._contact_force = float(contact_force_N)
        self._contact_latch = bool(contact_latch)
        self._rate = float(rate_hz)
        self._D_wall = self.DeclareVectorInputPort("D_wall", 1)
        self._F_normal = self.DeclareVectorInputPort("F_normal", 1)
        self._reset = self.DeclareVectorInputPort("reset", 1) if reset_input else None
        self._last = self.DeclareVectorInputPort("last", 5)
        self.DeclareVectorOutputPort(
            "y", sum(size for _, size in _OUTPUTS), Timed(self, self._calc),
            prerequisites_of_calc={self.all_input_ports_ticket(), self.time_ticket()})

    def _calc(self, context, out) -> None:
        S_f, latched, t_impact, felt, t_contact = self._last.Eval(context).tolist()
        t = TickTime(context.get_time(), self._rate)
        if (self._reset is not None and self._reset.HasValue(context)
                and float(self._reset.Eval(context)[0]) > 0.5):
            D_wall = float(self._D_wall.Eval(context)[0])
            if math.isfinite(D_wall):
                S_f = ForceSelection(D_wall, self._S_f_final, self._D_final, self._D_initial)
            latched = t_impact = felt = t_contact = 0.0
        else:
            touching = float(self._F_normal.Eval(context)[0]) >= self._contact_force  # NaN: no
            if touching and felt < 0.5:
                felt, t_contact = 1.0, t
            if latched < 0.5:
                D_wall = float(self._D_wall.Eval(context)[0])
                if math.isfinite(D_wall):
                    S_f = ForceSelection(
                        D_wall, self._S_f_final, self._D_final, self._D_initial)
                # else: hold the previous S_f.
                if S_f >= 1.0 or (touching and self._contact_latch):
                    S_f, latched, t_impact = 1.0, 1.0, t
        y = out.get_mutable_value()
        y[:] = (S_f, VelocitySelection(S_f), t_impact if latched > 0.5 else math.inf,
                t_contact if felt > 0.5 else math.inf, S_f, latched, t_impact, felt, t_contact)


class TransitionSelector(Diagram):
    """S_f and S_v of the force-controlled direction, the impact and contact times.

    At each tick t_k of ``rate_hz`` (offset 0) it answers the tick's inputs
    at once (no period added; evaluated between ticks, it answers the inputs
    of that moment with the last tick's time, and what it remembers changes
    only at the ticks). Before the latch, S_f = ForceSelection(D_wall)
    (Eq. 9). The latch closes, and t_impact is set to the tick's time, on
    the first tick where S_f reaches 1
    (D_wall <= D_final: Eq. 13's "when S_f reaches 1") or, with
    ``contact_latch`` (our addition, the default), where the filtered normal
    force F_normal >= contact_force_N (contact felt before the distance says
    so, e.g. with a biased distance). From then on S_f holds 1: the disc is
    on the wall (leaving contact is the business of a separate safety block,
    not this one). Before the latch t_impact = +inf.

    t_contact is the first tick where F_normal >= contact_force_N, whether
    before or after t_impact (+inf until then): the force loop's feedback
    starts there (see ``grinding.control.force_loop.ForceLoop``). F_normal is the
    moving average of the measured normal force, whose noise is the raw
    sensor's over sqrt(n), so a threshold of a newton or two is safe.

    Non-finite measurements: a NaN (or infinite) D_wall, e.g. a lost marker,
    holds the previous S_f rather than propagating it; a NaN F_normal never
    closes the latch. Before the first tick S_f = 0, unlatched, t_impact =
    t_contact = +inf.

    Optional ``reset`` input (declared with ``reset_input=True``): a tick
    where it is > 0.5 opens the latch (t_impact = t_contact = +inf, S_f =
    ForceSelection(D_wall) again), so that after a contact loss the disc
    re-approaches through the smooth transition and the force loop's F_d
    restarts its ramp at the next latch (the safety supervisor drives it,
    grinding.control.safety). Undeclared or unconnected, the latch never opens.

    One Python callback per tick (:class:`TransitionLatch`): S_v = 1 - S_f
    (Eq. 10) comes out of the same callback, and what the latch remembers
    is part of its output, sampled by a C++ memory and fed back, and a
    Selector hands out the ports (``ExportLawWithMemory``).

    .. pydrake_system::

        name: TransitionSelector
        input_ports:
        - D_wall
        - F_normal
        - reset (optional)
        output_ports:
        - S_f
        - S_v
        - t_impact
        - t_contact
    """

    def __init__(
        self,
        S_f_final: float,
        D_final: float,
        D_initial: float,
        contact_force_N: float,
        rate_hz: float,
        reset_input: bool = False,
        contact_latch: bool = True,
    ):
        """
        Args:
            S_f_final: S_f at D_initial, 0 < S_f_final < 1.
            D_final: End of the transition range [m], S_f = 1 at and below it.
            D_initial: Start of the transition range [m], > D_final.
            contact_force_N: Filtered normal force that means contact [N], > 0.
            rate_hz: Update rate [Hz] (500 Hz in the paper), > 0.
            reset_input: Declare the ``reset`` input port (see the class doc).
            contact_latch: The felt contact closes the latch too (see the
                class doc); false: only S_f reaching 1, as Eq. 13 is printed.
        """
        super().__init__()
        ValidateTransition(S_f_final, D_final, D_initial)
        if not (math.isfinite(contact_force_N) and contact_force_N > 0.0):
            raise ValueError(f"contact_force_N must be > 0, got {contact_force_N}")
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        builder = DiagramBuilder()
        law = builder.AddNamedSystem("latch", TransitionLatch(
            S_f_final, D_final, D_initial, contact_force_N, rate_hz, reset_input,
            contact_latch))
        ExportLawWithMemory(builder, law, _OUTPUTS, 1.0 / rate_hz)
        builder.BuildInto(self)


def ApproachSpeed(D_wall: float, creep_speed: float, deceleration: float,
                  creep_distance: float) -> float:
    """The approach schedule's speed limit at a distance D_wall from the wall [m/s] (ours).

    v(D) = sqrt(v_c^2 + 2 a (D - D_c)) beyond the creep distance D_c, v_c
    within it: the fastest approach that can decelerate at ``deceleration``
    a to the creep speed v_c by D_c, and then creeps. A non-finite D_wall (no
    distance known) gives v_c.

    Args:
        D_wall: The (filtered) distance to the wall [m].
        creep_speed: v_c [m/s], > 0 (grinding.config.CreepSpeed).
        deceleration: a [m/s^2], > 0.
        creep_distance: D_c [m], >= 0.

    Returns:
        The largest speed toward the wall the path may have there [m/s].
    """
    D_wall = float(D_wall)
    if not math.isfinite(D_wall) or D_wall <= creep_distance:
        return float(creep_speed)
    return math.sqrt(creep_speed * creep_speed + 2.0 * deceleration * (D_wall - creep_distance))


class ApproachSpeedLimit(LeafSystem):
    """The approach schedule (ours): the path's speed limit from D_wall, until the contact.

    Before the felt contact (t_contact = +inf) ``speed_limit`` is
    :func:`ApproachSpeed` of the distance, so the path (and with it the
    position loop) slows as the disc nears the wall and arrives at the creep
    speed; from the felt contact on it is +inf (the path runs as planned: the
    force loop holds the wall). After the transition's reset (a re-approach)
    t_contact is +inf again and the limit applies again. One Python callback
    per evaluation, at the control ticks (its consumer, the trajectory
    generator, reads it in its update).

    .. pydrake_system::

        name: ApproachSpeedLimit
        input_ports:
        - D_wall
        - t_contact
        output_ports:
        - speed_limit
    """

    def __init__(self, creep_speed: float, deceleration: float, creep_distance: float):
        """
        Args:
            creep_speed: v_c [m/s], > 0.
            deceleration: a [m/s^2], > 0.
            creep_distance: D_c [m], >= 0.
        """
        super().__init__()
        for name, value in (("creep_speed", creep_speed), ("deceleration", deceleration)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value}")
        if not (math.isfinite(creep_distance) and creep_distance >= 0.0):
            raise ValueError(f"creep_distance must be >= 0, got {creep_distance}")
        self._v_c, self._a, self._D_c = float(creep_speed), float(deceleration), float(
            creep_distance)
        self._D_wall = self.DeclareVectorInputPort("D_wall", 1)
        self._t_contact = self.DeclareVectorInputPort("t_contact", 1)
        self.DeclareVectorOutputPort(
            "speed_limit", 1, Timed(self, self._calc),
            prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context, out) -> None:
        if math.isfinite(float(self._t_contact.Eval(context)[0])):
            out.SetAtIndex(0, math.inf)
            return
        out.SetAtIndex(0, ApproachSpeed(self._D_wall.Eval(context)[0], self._v_c, self._a,
                                        self._D_c))
