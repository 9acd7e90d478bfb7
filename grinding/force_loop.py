"""The force loop (Eq. 7, 13) and the moving-average filter of the force.

Sign convention: forces along the force-controlled direction are positive
when the disc presses the wall (F_d, F_res, F_cmd), and the tool's velocity
v_n along that direction is positive toward the wall.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


def ForceReference(
    t: float, t_impact: float, F_final: float, w: float, F_0: float
) -> float:
    """F_d(t), the desired normal force after impact (Eq. 13).

    F_d = 0 for t <= t_impact (t_impact = +inf before impact), a ramp
    F_0 + r_f (t - t_impact) for t_impact < t <= t_impact + w, and F_final
    afterwards. The paper prints r_f = F_final / w, with which F_d jumps by F_0
    at t_impact + w whenever F_0 != 0; our reading is r_f = (F_final - F_0) / w,
    so F_d is continuous after the impact (identical to the paper's when
    F_0 = 0). With w = 0 the reference steps to F_final just after t_impact.

    Args:
        t: Time [s].
        t_impact: Impact time [s] (+inf before impact).
        F_final: F_final^d, the final desired force [N].
        w: Duration of the ramp [s], >= 0.
        F_0: Initial value of the ramp [N].

    Returns:
        F_d [N].

    Raises:
        ValueError: t or t_impact is NaN, or w < 0.
    """
    t, t_impact = float(t), float(t_impact)
    if math.isnan(t):
        raise ValueError("t must not be NaN")
    if math.isnan(t_impact):
        raise ValueError("t_impact must not be NaN (use +inf before impact)")
    if not (w >= 0.0):
        raise ValueError(f"w must be >= 0, got {w}")
    if t <= t_impact:
        return 0.0
    if t <= t_impact + w:
        return F_0 + (F_final - F_0) / w * (t - t_impact)
    return float(F_final)


def ForceCommand(
    F_d: float, F_res: float, K_PF: float, D_f: float = 0.0, v_n: float = 0.0
) -> float:
    """F_cmd = F_d + K_PF (F_d - F_res) - D_f v_n (Eq. 7, plus a damping term).

    Eq. 7 has no damping along the force-controlled direction, so with a stiff
    contact the arm's momentum at touch-down turns into an impact. D_f adds
    viscous damping along that direction; D_f = 0 is the paper's law as
    printed.

    Args:
        F_d: Desired force [N] (Eq. 13).
        F_res: Measured (filtered) reaction force [N], positive pressing.
        K_PF: Proportional force gain [-], >= 0.
        D_f: Damping along the force direction [N.s/m], >= 0.
        v_n: Tool velocity along the force direction [m/s], + toward the wall.

    Returns:
        F_cmd [N].

    Raises:
        ValueError: K_PF or D_f is negative or NaN.
    """
    if not (K_PF >= 0.0):
        raise ValueError(f"K_PF must be >= 0, got {K_PF}")
    if not (D_f >= 0.0):
        raise ValueError(f"D_f must be >= 0, got {D_f}")
    return float(F_d + K_PF * (F_d - F_res) - D_f * v_n)


def MovingAverageStep(
    buffer: np.ndarray, index: int, count: int, sample: float
) -> tuple[np.ndarray, int, int, float]:
    """One sample of the moving average H(n) = (sum of the last n samples) / n.

    The mean is recomputed exactly from the buffer each sample (np.mean of at
    most n values; cheap for n = 200, and no running-sum drift). Over the first
    k < n samples it is the mean of those k samples, not diluted by the empty
    slots. A non-finite sample is skipped: the state is returned unchanged and
    the mean is that of the samples held so far (0 if there are none).

    Args:
        buffer: Ring buffer of the last n samples (not modified).
        index: Slot the next sample is written to, in [0, n).
        count: Number of samples held, in [0, n].
        sample: The new sample.

    Returns:
        (buffer, index, count, mean) after the sample.
    """
    buffer = np.array(buffer, dtype=float)
    n = buffer.size
    index, count = int(index), int(count)
    sample = float(sample)
    if math.isfinite(sample):
        buffer[index] = sample
        index = (index + 1) % n
        count = min(count + 1, n)
    # The ring is filled from slot 0, so the first `count` slots are the held ones.
    mean = float(np.mean(buffer[:count])) if count > 0 else 0.0
    return buffer, index, count, mean


class MovingAverageFilter(LeafSystem):
    """The paper's moving-average filter H(n) of the measured force.

    Samples F_measured at ``rate_hz`` (a periodic discrete update at offset 0)
    and outputs the mean of the last n samples (MovingAverageStep): n = 200 at
    the sensor's 1000 Hz in the paper. Over the first k < n samples the output
    is the mean of those k samples; before the first sample it is 0. A NaN (or
    infinite) sample is skipped, holding the previous mean. For a ramp input
    the output lags by (n - 1) / 2 samples.

    Discrete state, three groups: F_filtered (1), the ring buffer (n), and
    [write index, count of samples held (<= n)].

    .. pydrake_system::

        name: MovingAverageFilter
        input_ports:
        - F_measured
        output_ports:
        - F_filtered
    """

    def __init__(self, n: int, rate_hz: float):
        """
        Args:
            n: Number of samples averaged, >= 1.
            rate_hz: Sampling rate [Hz] (the sensor's: 1000 Hz), > 0.
        """
        super().__init__()
        if int(n) != n or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n}")
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self._n = int(n)
        self._input = self.DeclareVectorInputPort("F_measured", 1)
        self._mean = self.DeclareDiscreteState(1)
        self._buffer = self.DeclareDiscreteState(self._n)
        self._counters = self.DeclareDiscreteState(2)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate_hz, 0.0, self._update)
        self.DeclareStateOutputPort("F_filtered", self._mean)

    def _update(self, context, discrete_state) -> None:
        buffer = context.get_discrete_state(self._buffer).get_value()
        index, count = context.get_discrete_state(self._counters).get_value()
        sample = self._input.Eval(context)[0]
        buffer, index, count, mean = MovingAverageStep(
            buffer, int(round(index)), int(round(count)), sample
        )
        discrete_state.get_mutable_vector(self._buffer).SetFromVector(buffer)
        discrete_state.get_mutable_vector(self._counters).SetFromVector([index, count])
        discrete_state.get_mutable_vector(self._mean).SetFromVector([mean])


# Indices in ForceLoop's discrete state.
_F_D, _F_CMD = 0, 1


class ForceLoop(LeafSystem):
    """The force loop: F_d (Eq. 13) and F_cmd (Eq. 7 with damping D_f).

    Runs at ``rate_hz`` (a periodic discrete update at offset 0, plus the same
    update at initialization); each tick at time t_k it stores
    F_d = ForceReference(t_k, t_impact, F_final, w, F_0) and
    F_cmd = ForceCommand(F_d, F_filtered, K_PF, D_f, v_normal).

    Before impact (t_impact = +inf) F_d = 0 and Eq. 7 gives
    F_cmd = -K_PF F_res - D_f v_n: the paper's law as printed. It is applied
    through S_f, which is small far from the wall, so it only matters near the
    wall. If F_filtered or v_normal is not finite the tick holds the previous
    outputs. The default (pre-initialization) state is F_d = F_cmd = 0.

    Discrete state (one group): [F_d, F_cmd] [N].

    .. pydrake_system::

        name: ForceLoop
        input_ports:
        - t_impact
        - F_filtered
        - v_normal
        output_ports:
        - F_d
        - F_cmd
    """

    def __init__(
        self,
        F_final: float,
        w: float,
        F_0: float,
        K_PF: float,
        D_f: float,
        rate_hz: float,
    ):
        """
        Args:
            F_final: F_final^d, the final desired force [N] (80 N in the paper).
            w: Duration of the force ramp [s], >= 0.
            F_0: Initial value of the ramp [N].
            K_PF: Proportional force gain [-], >= 0.
            D_f: Damping along the force direction [N.s/m], >= 0 (0: Eq. 7).
            rate_hz: Update rate [Hz] (500 Hz in the paper), > 0.
        """
        super().__init__()
        for name, value in (("F_final", F_final), ("F_0", F_0)):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        for name, value in (("w", w), ("K_PF", K_PF), ("D_f", D_f)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self._F_final, self._w, self._F_0 = float(F_final), float(w), float(F_0)
        self._K_PF, self._D_f = float(K_PF), float(D_f)

        self._t_impact = self.DeclareVectorInputPort("t_impact", 1)
        self._F_filtered = self.DeclareVectorInputPort("F_filtered", 1)
        self._v_normal = self.DeclareVectorInputPort("v_normal", 1)
        self._state = self.DeclareDiscreteState(2)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate_hz, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)

        ticket = {self.xd_ticket()}
        self.DeclareVectorOutputPort(
            "F_d", 1, self._calc_F_d, prerequisites_of_calc=ticket
        )
        self.DeclareVectorOutputPort(
            "F_cmd", 1, self._calc_F_cmd, prerequisites_of_calc=ticket
        )

    def _update(self, context, discrete_state) -> None:
        t_impact = float(self._t_impact.Eval(context)[0])
        F_res = float(self._F_filtered.Eval(context)[0])
        v_n = float(self._v_normal.Eval(context)[0])
        if not (math.isfinite(F_res) and math.isfinite(v_n)):
            return  # Hold the previous outputs.
        if math.isnan(t_impact):
            t_impact = math.inf  # No impact known.
        F_d = ForceReference(
            context.get_time(), t_impact, self._F_final, self._w, self._F_0
        )
        F_cmd = ForceCommand(F_d, F_res, self._K_PF, self._D_f, v_n)
        discrete_state.get_mutable_vector(self._state).SetFromVector([F_d, F_cmd])

    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()

    def _calc_F_d(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._x(context)[_F_D])

    def _calc_F_cmd(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._x(context)[_F_CMD])
