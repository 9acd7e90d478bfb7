"""The simulated wrist force/torque sensor.

Convention (ATI's): the sensor reports the wrench that the tool applies to the
sensor's tool-side face, about the measuring frame's origin So, expressed in S,
as Drake's spatial-force order ``[tx, ty, tz, fx, fy, fz]``. At rest in free
space it reads the tool's weight; pressing the disc on a wall it reads the
wall's push transmitted through the tool (toward the robot, -Sz).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, MatrixGain, Sine, ZeroOrderHold

from grinding.config import Scenario
from grinding.framework.callback_times import StationBlock, Timed


def WrenchOnSensor(F_CJc_Jc: np.ndarray) -> np.ndarray:
    """The tool's wrench on the sensor from Drake's reaction at the weld joint.

    Drake's reaction force port gives the spatial force on the weld's child
    body (the tool) at Jc, expressed in Jc; the sensor's measuring frame S is
    Jc. By Newton's third law the sensor feels its negative.
    """
    return -np.asarray(F_CJc_Jc, float)


@StationBlock
class WeldWrench(LeafSystem):
    """:func:`WrenchOnSensor` of one weld's reaction, from the plant's reaction forces.

    One Python callback per plant step (the reaction forces change only
    there).

    .. pydrake_system::

        name: WeldWrench
        input_ports:
        - reaction_forces
        output_ports:
        - wrench_S
    """

    def __init__(self, weld_joint_index: int):
        super().__init__()
        self._weld = int(weld_joint_index)
        self._reaction = self.DeclareAbstractInputPort(
            "reaction_forces", Value[list[SpatialForce]]([]))
        self.DeclareVectorOutputPort("wrench_S", 6, Timed(self, self._calc),
                                     prerequisites_of_calc={self._reaction.ticket()})

    def _calc(self, context, output) -> None:
        output.SetFromVector(WrenchOnSensor(
            self._reaction.Eval(context)[self._weld].get_coeffs()))


class ForceTorqueSensor(Diagram):
    """Samples the reaction at the sensor weld at the sensor's rate, with noise.

    The sample held at each tick of ``rate_hz`` (offset 0) is
    ``WrenchOnSensor(reaction) + noise`` at that tick; the noise input is
    expected to be zero-mean white noise already scaled to the sensor's
    standard deviations (see ``grinding.diagrams.station``). The weld's
    wrench is :class:`WeldWrench` (one Python callback per plant step), the
    noise's sum and the sample-and-hold are Drake's C++ Adder and
    ZeroOrderHold.

    .. pydrake_system::

        name: ForceTorqueSensor
        input_ports:
        - reaction_forces
        - noise
        output_ports:
        - wrench_S
    """

    def __init__(self, weld_joint_index: int, rate_hz: float):
        """
        Args:
            weld_joint_index: JointIndex of the sensor-tool weld in the plant.
            rate_hz: Sampling rate [Hz] (1000 Hz in the paper).
        """
        super().__init__()
        builder = DiagramBuilder()
        wrench = builder.AddNamedSystem("weld_wrench", WeldWrench(weld_joint_index))
        noisy = builder.AddNamedSystem("plus_noise", Adder(2, 6))
        sample = builder.AddNamedSystem("sample", ZeroOrderHold(1.0 / rate_hz, 6))
        builder.Connect(wrench.get_output_port(), noisy.get_input_port(0))
        builder.Connect(noisy.get_output_port(), sample.get_input_port())
        builder.ExportInput(wrench.get_input_port(), "reaction_forces")
        builder.ExportInput(noisy.get_input_port(1), "noise")
        builder.ExportOutput(sample.get_output_port(), "wrench_S")
        builder.BuildInto(self)


def VibrationWrench(t: float, amplitudes_N, omega_rad_per_s: float, lever_m: float) -> np.ndarray:
    """The spindle's vibration in the F/T signal at time t: [tx ty tz fx fy fz] in S.

    Harmonic k (1-based) is a force of amplitude ``amplitudes_N[k-1]`` rotating
    in the disc's plane (Sx, Sy) at k w, f_k = A_k (cos k w t, sin k w t, 0),
    acting a lever L along Sz from S: its moment is (0, 0, L) x f_k.
    """
    f = np.zeros(3)
    for k, a in enumerate(amplitudes_N, start=1):
        f += a * np.array([math.cos(k * omega_rad_per_s * t),
                           math.sin(k * omega_rad_per_s * t), 0.0])
    return np.concatenate([[-lever_m * f[1], lever_m * f[0], 0.0], f])


class SpindleVibration(Diagram):
    """The spindle's vibration as an F/T disturbance: :func:`VibrationWrench` in C++ blocks.

    A Drake ``Sine`` (four channels per harmonic: fx, fy and their moments)
    and a ``MatrixGain`` summing them into the 6-vector ``wrench_S``. The
    amplitudes are ``ft_sensor.vibration_force_N``, the speed
    ``tool.spindle_rpm``, the lever from S to the disc's mid-plane.

    .. pydrake_system::

        name: SpindleVibration
        output_ports:
        - wrench_S
    """

    def __init__(self, scenario: Scenario):
        super().__init__()
        tool = scenario.tool
        omega = tool.spindle_rpm * 2.0 * math.pi / 60.0
        lever = tool.tool_length_m - tool.disc_thickness_m / 2
        amplitudes, frequencies, phases = [], [], []
        gain = np.zeros((6, 4 * len(scenario.ft_sensor.vibration_force_N)))
        for k, a in enumerate(scenario.ft_sensor.vibration_force_N):
            w = (k + 1) * omega
            # fx = a cos, fy = a sin, tx = -L fy = L a sin(. + pi), ty = L fx.
            amplitudes += [a, a, lever * a, lever * a]
            frequencies += [w] * 4
            phases += [math.pi / 2, 0.0, math.pi, math.pi / 2]
            for channel, row in enumerate((3, 4, 0, 1)):
                gain[row, 4 * k + channel] = 1.0
        builder = DiagramBuilder()
        sine = builder.AddNamedSystem("sine", Sine(
            np.array(amplitudes), np.array(frequencies), np.array(phases)))
        total = builder.AddNamedSystem("sum", MatrixGain(gain))
        builder.Connect(sine.get_output_port(0), total.get_input_port())
        builder.ExportOutput(total.get_output_port(), "wrench_S")
        builder.BuildInto(self)
