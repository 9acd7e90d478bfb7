"""From the F/T sensor and the arm's pose to the wall's normal force and D_wall."""

import math

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import MatrixGain

from grinding.config import Scenario
from grinding.control.force_loop import MovingAverageFilter
from grinding.framework.callback_times import Timed
from grinding.framework.selectors import ExportLawWithMemory
from grinding.framework.tick_time import TickTime
from grinding.model.cell_model import AverageOffset, DiscWallDistance, ToolMass, WallFacePose

G_W = np.array([0.0, 0.0, -9.81])


def NormalForce(wrench_S: np.ndarray, R_WS: np.ndarray, tool_mass_kg: float,
                n_W: np.ndarray) -> float:
    """F_res: the wall's push on the disc along its normal [N], >0 pressing.

    The sensor carries the wall's push and the tool's weight (quasi-static):
    f_S = R_SW (F_wall + m g), so F_wall . n = (R_WS f_S - m g) . n.
    """
    return float(WallForce(wrench_S, R_WS, tool_mass_kg) @ n_W)


def LateralForce(wrench_S: np.ndarray, R_WS: np.ndarray, tool_mass_kg: float,
                 n_W: np.ndarray) -> np.ndarray:
    """The wall's force on the disc in the wall's plane [N], in W.

    F_wall = R_WS f_S - m g (as in :func:`NormalForce`), less its component
    along n: the grinding process's tangential force (and any friction).
    """
    f_W = WallForce(wrench_S, R_WS, tool_mass_kg)
    return f_W - n_W * float(f_W @ n_W)


def WallForce(wrench_S: np.ndarray, R_WS: np.ndarray, tool_mass_kg: float) -> np.ndarray:
    """The wall's force on the disc in W [N]: F_wall = R_WS f_S - m g (quasi-static).

    :func:`NormalForce` and :func:`LateralForce` are its components along and
    across the wall normal.
    """
    return R_WS @ wrench_S[3:] - tool_mass_kg * G_W


def _NormalRows(n_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n^T, I - n n^T): a W vector's component along n_W, and its part in the wall's plane."""
    n = np.asarray(n_W, float).reshape(1, 3)
    return n, np.eye(3) - n.T @ n


class WallForceEstimate(LeafSystem):
    """The wall's force on the disc in W (:func:`WallForce`), from the F/T wrench.

    The wrench is sampled at the sensor's rate, faster than the control
    tick, and this block is the only one that reads it, so it also guards
    it: a wrench with a non-finite element gives the last finite estimate
    (``last``, this block's own output at the previous sample, fed back by
    :class:`NormalForceEstimate`'s memory), so a NaN reaches neither the
    filter nor the laws (the supervisor sees the raw wrench and holds). One
    Python callback per sample.

    .. pydrake_system::

        name: WallForceEstimate
        input_ports:
        - wrench_S
        - R_WS
        - last
        output_ports:
        - F_wall_W
    """

    def __init__(self, tool_mass_kg: float):
        super().__init__()
        self._m = float(tool_mass_kg)
        self._w = self.DeclareVectorInputPort("wrench_S", 6)
        self._R = self.DeclareVectorInputPort("R_WS", 9)
        self._last = self.DeclareVectorInputPort("last", 3)
        self.DeclareVectorOutputPort("F_wall_W", 3, Timed(self, self._calc),
                                     prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context, out) -> None:
        wrench = self._w.Eval(context)
        F = WallForce(wrench, self._R.Eval(context).reshape(3, 3), self._m)
        out.SetFromVector(F if np.isfinite(F).all() else self._last.Eval(context))


class NormalForceEstimate(Diagram):
    """The measured normal force F_res, the tool's velocity along -n, and the
    measured lateral force (the wall's in-plane force on the disc, in W).

    A diagram: :class:`WallForceEstimate` computes the wall's force F_wall_W
    (also an output) in one Python callback per F/T sample (its last finite
    value held by a C++ memory at ``ft_sensor.rate_hz``, wired by
    ``ExportLawWithMemory``); MatrixGains take its component along the wall
    normal n (F_normal, :func:`NormalForce`) and in the wall's plane
    (F_lateral_W, :func:`LateralForce`), and v_normal = -n . v_disc_W.

    .. pydrake_system::

        name: NormalForceEstimate
        input_ports:
        - wrench_S
        - R_WS
        - v_disc_W
        output_ports:
        - F_wall_W
        - F_normal
        - v_normal
        - F_lateral_W
    """

    def __init__(self, scenario: Scenario):
        super().__init__()
        n_row, in_plane = _NormalRows(WallFacePose(scenario.wall).rotation().matrix()[:, 2])
        builder = DiagramBuilder()
        leaf = builder.AddNamedSystem("wall_force", WallForceEstimate(ToolMass(scenario.tool)))
        F_W = ExportLawWithMemory(builder, leaf, None,
                                  1.0 / scenario.ft_sensor.rate_hz)["F_wall_W"]
        normal = builder.AddNamedSystem("F_normal", MatrixGain(n_row))
        lateral = builder.AddNamedSystem("F_lateral_W", MatrixGain(in_plane))
        speed = builder.AddNamedSystem("v_normal", MatrixGain(-n_row))
        builder.Connect(F_W, normal.get_input_port())
        builder.Connect(F_W, lateral.get_input_port())
        builder.ExportInput(speed.get_input_port(), "v_disc_W")
        builder.ExportOutput(normal.get_output_port(), "F_normal")
        builder.ExportOutput(speed.get_output_port(), "v_normal")
        builder.ExportOutput(lateral.get_output_port(), "F_lateral_W")
        builder.BuildInto(self)


class WallForceFilter(Diagram):
    """The paper's moving-average filter H(n) of the measured force, normal and lateral.

    One :class:`grinding.control.force_loop.MovingAverageFilter` (n samples at
    ``rate_hz``, Drake's C++ blocks) of the wall's force F_wall_W, then its
    components along the wall normal (F_filtered, the force loop's and the
    transition's F_res) and in the wall's plane (F_lateral_W, for the wrist's
    moment compensation), by MatrixGains: no Python callback. The mean of
    the projections is the projection of the mean, so this equals filtering
    F_normal and F_lateral_W each (tested). The sample of a tick is in that
    tick's mean (no period added). With ``n_lateral`` (and not n) the lateral
    force has a moving average of its own, of that many samples
    (``gains.wrist_moment_filter_samples``, for the wrist-moment compensation).

    .. pydrake_system::

        name: WallForceFilter
        input_ports:
        - F_wall_W
        output_ports:
        - F_filtered
        - F_lateral_W
    """

    def __init__(self, scenario: Scenario, n: int, rate_hz: float,
                 n_lateral: int | None = None):
        super().__init__()
        n_row, in_plane = _NormalRows(WallFacePose(scenario.wall).rotation().matrix()[:, 2])
        builder = DiagramBuilder()
        mean = builder.AddNamedSystem("moving_average", MovingAverageFilter(n, rate_hz, size=3))
        builder.ExportInput(mean.get_input_port(), "F_wall_W")
        lateral = mean
        if n_lateral is not None and n_lateral != n:
            lateral = builder.AddNamedSystem("lateral_moving_average", MovingAverageFilter(
                n_lateral, rate_hz, size=3))
            builder.ConnectInput("F_wall_W", lateral.get_input_port())
        for name, rows, source in (("F_filtered", n_row, mean),
                                   ("F_lateral_W", in_plane, lateral)):
            gain = builder.AddNamedSystem(name, MatrixGain(rows))
            builder.Connect(source.get_output_port(), gain.get_input_port())
            builder.ExportOutput(gain.get_output_port(), name)
        builder.BuildInto(self)


class GeometricWallDistance(LeafSystem):
    """D_wall from the arm's kinematics and the scenario's wall pose, plus noise.

    This stands in for the camera (see the ``D_wall`` port of the controller);
    ``noise`` is a unit white-noise input scaled here by
    ``control.distance_noise_std_m``.

    .. pydrake_system::

        name: GeometricWallDistance
        input_ports:
        - p_disc_W
        - tool_axis_W
        - noise
        output_ports:
        - D_wall
    """

    def __init__(self, scenario: Scenario):
        super().__init__()
        X_WP = WallFacePose(scenario.wall)
        self._p_WP = X_WP.translation().copy()
        self._n_W = X_WP.rotation().matrix()[:, 2]
        self._R = scenario.tool.disc_diameter_m / 2
        self._std = scenario.control.distance_noise_std_m
        self._p = self.DeclareVectorInputPort("p_disc_W", 3)
        self._axis = self.DeclareVectorInputPort("tool_axis_W", 3)
        self._noise = self.DeclareVectorInputPort("noise", 1)
        self.DeclareVectorOutputPort("D_wall", 1, Timed(self, self._calc),
                                     prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context, out) -> None:
        out.SetAtIndex(0, DiscWallDistance(
            self._p.Eval(context), self._axis.Eval(context), self._R, self._p_WP, self._n_W)
            + self._std * float(self._noise.Eval(context)[0]))


def WallOffsetStep(offset_last: float, samples: int, D_measured: float, D_kinematic: float,
                   samples_averaged: int) -> tuple[float, int]:
    """One tick of the wall-distance estimate (ours): (the wall's offset, good samples).

    The wall does not move: the measured distance is the distance the arm's
    kinematics give to the wall the controller is told (D_kinematic: the disc
    face's nearest rim point, :func:`grinding.model.cell_model.DiscWallDistance`,
    exact for the arm's own motion, tilt included) plus an offset, where the
    real wall lies off the told one, plus noise. The offset D_measured -
    D_kinematic is averaged (:func:`grinding.model.cell_model.AverageOffset`,
    the camera's wall offset's average: the mean of the first
    ``samples_averaged`` ticks, then exponential over about as many), and the
    estimate is D_kinematic + offset: the measurement's mean without its
    noise (over sqrt(2 n): 0.1 mm for 1 mm over n = 50 ticks, 0.1 s at 500 Hz)
    and with no lag on the arm's motion. A non-finite measurement (a lost
    marker) keeps the offset; before the first finite one there is none (NaN).

    Args:
        offset_last: The previous offset [m] (ignored while samples is 0).
        samples: How many good measurements it holds (0: none yet).
        D_measured: The tick's measured D_wall [m] (NaN or inf: none).
        D_kinematic: The tick's distance from the kinematics [m].
        samples_averaged: n, >= 1.
    """
    innovation = float(D_measured) - float(D_kinematic)
    if not math.isfinite(innovation):
        return (float(offset_last) if samples > 0 else math.nan), samples
    previous = float(offset_last) if samples > 0 else 0.0  # the first sample sets it
    return AverageOffset(previous, innovation, samples, samples_averaged), samples + 1


# WallDistanceLaw's output vector: the estimate, then what it remembers: the
# wall's offset, how many samples it holds and the tick it was taken at.
_ESTIMATE_OUTPUTS = (("D_wall", 1), ("memory", 3))


class WallDistanceLaw(LeafSystem):
    """WallDistanceEstimate's law: the tick's estimate from the tick's inputs.

    One Python callback per tick; ``last`` is its memory ([offset, samples,
    tick time]) of the previous tick. Read again at a tick it has already
    taken (the logger reads after the tick's updates), it answers from that
    tick's offset rather than taking a second step.

    .. pydrake_system::

        name: WallDistanceLaw
        input_ports:
        - D_measured
        - p_disc_W
        - tool_axis_W
        - last
        output_ports:
        - y
    """

    def __init__(self, scenario: Scenario, time_constant_s: float, rate_hz: float):
        super().__init__()
        X_WP = WallFacePose(scenario.wall)
        self._p_WP = X_WP.translation().copy()
        self._n_W = X_WP.rotation().matrix()[:, 2].copy()
        self._R = scenario.tool.disc_diameter_m / 2
        self._rate = float(rate_hz)
        self._n = max(1, round(float(time_constant_s) * self._rate))
        self._D = self.DeclareVectorInputPort("D_measured", 1)
        self._p = self.DeclareVectorInputPort("p_disc_W", 3)
        self._axis = self.DeclareVectorInputPort("tool_axis_W", 3)
        self._last = self.DeclareVectorInputPort("last", 3)
        self.DeclareVectorOutputPort(
            "y", 4, Timed(self, self._calc),
            prerequisites_of_calc={self.all_input_ports_ticket(), self.time_ticket()})

    def _calc(self, context, out) -> None:
        offset, samples, tick_last = self._last.Eval(context).tolist()
        kinematic = DiscWallDistance(self._p.Eval(context), self._axis.Eval(context), self._R,
                                     self._p_WP, self._n_W)
        tick = TickTime(context.get_time(), self._rate)
        if not (samples > 0 and tick == tick_last):  # a new tick: take its step
            offset, samples = WallOffsetStep(offset, int(samples),
                                             float(self._D.Eval(context)[0]), kinematic, self._n)
        out.SetFromVector([kinematic + offset, offset, samples, tick])


class WallDistanceEstimate(Diagram):
    """D_wall for the transition (ours): the measured distance fused with the arm's kinematics.

    Eq. 9 as printed takes D_wall as measured, and its noise (the camera's
    1 mm precision) makes S_f reach 1, and latch t_impact, before the disc
    touches. This estimate (:func:`WallOffsetStep`, at ``rate_hz``) averages
    the wall's offset from the told wall over ``time_constant_s`` (that many
    ticks) while the kinematics carry the arm's motion, so it has the measurement's mean
    without its noise and without lag (``transition.distance_filter_time_s``;
    0: the controller uses the measurement, as printed, and builds none). Its
    output at a tick includes that tick's measurement (no period added).

    .. pydrake_system::

        name: WallDistanceEstimate
        input_ports:
        - D_measured
        - p_disc_W
        - tool_axis_W
        output_ports:
        - D_wall
    """

    def __init__(self, scenario: Scenario, time_constant_s: float, rate_hz: float):
        """
        Args:
            scenario: The wall the controller is told and the disc's size.
            time_constant_s: tau [s], > 0.
            rate_hz: The control rate [Hz], > 0.
        """
        super().__init__()
        for name, value in (("time_constant_s", time_constant_s), ("rate_hz", rate_hz)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value}")
        builder = DiagramBuilder()
        law = builder.AddNamedSystem("law", WallDistanceLaw(scenario, time_constant_s, rate_hz))
        ExportLawWithMemory(builder, law, _ESTIMATE_OUTPUTS, 1.0 / rate_hz)
        builder.BuildInto(self)
