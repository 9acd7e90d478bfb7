"""The hardware interface: the simulated cell's ports, backed by LCM.

``MakeLcmStation(scenario, lcm)`` exports the controller-facing ports of
``grinding.diagrams.station`` with the same names, sizes and meanings, so the
controller diagram cannot tell them apart (``grinding.diagrams.station.MakeStation``
chooses by ``hardware.interface``):

Inputs:
    joint_position_command, joint_torque_command  -> ``lcmt_iiwa_command``
        (IiwaCommandSender, position and torque mode) on
        ``hardware.command_channel``, published when the loop forces it
        (``grinding.diagrams.lcm_loop``: once a control tick, after the tick).
    joint_stiffness, joint_damping  the bridge sets the impedance from its
        own configuration (FRI 1.x takes it in each packet, lcmt_iiwa_command
        has no field for it); ``ImpedanceCheck`` fails loudly if the
        controller ever commands another one than the bridge sends.

Outputs:
    joint_position_measured, joint_velocity_estimated, joint_torque_measured,
    joint_torque_external  <- ``lcmt_iiwa_status`` on ``hardware.status_channel``
        (``StatusSerializer`` and ``StatusReceiver``: zeros before the first
        message, NaN from one that is not of 7 joints)
    ft_wrench_S  <- ``lcmt_force_torque`` on ``hardware.ft_channel``
        ([tx ty tz fx fy fz] in S; see ``grinding.hardware.lcm_messages``)
    camera_rgb   <- ``lcmt_image`` on ``hardware.camera_channel`` (only if
        ``camera.enabled``): any process publishing the camera's frames,
        e.g. one reading a local OpenCV capture and encoding each frame with
        ``grinding.hardware.lcm_messages.EncodeRgbaImage``.

There is no ground truth (no ``true_*`` ports): metrics on hardware come
from the measured signals. The subscribers latch each message into the
Context when the simulator next steps; nothing here polls LCM (the loop, or
the bridge in the same process, calls ``HandleSubscriptions``).
"""

from __future__ import annotations

import numpy as np
from drake import lcmt_force_torque, lcmt_iiwa_command, lcmt_image
from pydrake.common.value import Value
from pydrake.manipulation import IiwaCommandSender, IiwaControlMode
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem, TriggerType
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem, SerializerInterface
from pydrake.systems.sensors import ImageRgba8U

from grinding.config import Scenario
from grinding.control.wrist_impedance import JointImpedanceCommands
from grinding.framework.callback_times import StationBlock, Timed
from grinding.framework.selectors import AddSelectors
from grinding.hardware.lcm_messages import (
    STATUS_MEASUREMENTS,
    DecodeImageToRgba,
    EncodeStatus,
    StatusMeasurements,
    WrenchFromLcm,
    WrenchToLcm,
)


class WrenchSerializer(SerializerInterface):
    """An ``lcmt_force_torque``'s serializer that keeps the wrench, not the message.

    The subscriber decodes each message once, on arrival, into [tx ty tz fx
    fy fz] in S (a numpy array: a Python message in the Context would be
    deep-copied, field by field, at every unrestricted update of the loop,
    several times a tick).
    """

    def __init__(self):
        super().__init__()

    def CreateDefaultValue(self):
        return Value[object](np.zeros(6))

    def Deserialize(self, buffer, abstract_value) -> None:
        abstract_value.set_value(WrenchFromLcm(lcmt_force_torque.decode(buffer)))

    def Serialize(self, abstract_value) -> bytes:
        return WrenchToLcm(abstract_value.get_value(), 0).encode()


class StatusSerializer(SerializerInterface):
    """An ``lcmt_iiwa_status``'s serializer that keeps what the controller reads of it.

    The subscriber decodes each message once, on arrival, into
    ``StatusMeasurements`` (28 numbers: q, v, tau_measured, tau_external; NaN
    from a message that is not of 7 joints; zeros before the first).
    """

    def __init__(self):
        super().__init__()

    def CreateDefaultValue(self):
        return Value[object](np.zeros(28))

    def Deserialize(self, buffer, abstract_value) -> None:
        abstract_value.set_value(StatusMeasurements(buffer))

    def Serialize(self, abstract_value) -> bytes:
        q, v, tau, tau_ext = np.split(np.asarray(abstract_value.get_value(), float), 4)
        return EncodeStatus(0, q, v, q, q, tau, tau, tau_ext)


@StationBlock
class StatusReceiver(LeafSystem):
    """The status's measurements as one vector, from the subscriber's value.

    Its output depends on its input alone, so it is computed once per status
    message. (pydrake's IiwaStatusReceiver declares its outputs on every
    source, time among them: each step of the controller's Simulator, the
    F/T filter's too, computed it again, and the arm's kinematics after it.)
    A C++ Selector hands out the four ports (``STATUS_MEASUREMENTS``).

    .. pydrake_system::

        name: StatusReceiver
        input_ports:
        - status
        output_ports:
        - measurements
    """

    def __init__(self):
        super().__init__()
        self._msg = self.DeclareAbstractInputPort("status", Value[object](np.zeros(28)))
        self.DeclareVectorOutputPort(
            "measurements", 28, Timed(self, lambda c, o: o.SetFromVector(self._msg.Eval(c))),
            prerequisites_of_calc={self._msg.ticket()})


@StationBlock
class ForceTorqueReceiver(LeafSystem):
    """The F/T wrench [tx ty tz fx fy fz] in S, from the subscriber's value.

    The subscriber (``WrenchSerializer``) holds the last message's wrench
    (zeros before the first); one Python callback per message.

    .. pydrake_system::

        name: ForceTorqueReceiver
        input_ports:
        - wrench
        output_ports:
        - wrench_S
    """

    def __init__(self):
        super().__init__()
        self._msg = self.DeclareAbstractInputPort("wrench", Value[object](np.zeros(6)))
        self.DeclareVectorOutputPort(
            "wrench_S", 6, Timed(self, lambda c, o: o.SetFromVector(self._msg.Eval(c))),
            prerequisites_of_calc={self._msg.ticket()})


@StationBlock
class LcmImageToRgba(LeafSystem):
    """An ``ImageRgba8U`` from an ``lcmt_image`` (black until the first frame).

    .. pydrake_system::

        name: LcmImageToRgba
        input_ports:
        - lcmt_image
        output_ports:
        - color_image
    """

    def __init__(self, width: int, height: int):
        super().__init__()
        self._size = (width, height)
        self._msg = self.DeclareAbstractInputPort("lcmt_image", Value[object](lcmt_image()))
        self.DeclareAbstractOutputPort(
            "color_image", lambda: Value(ImageRgba8U(width, height)), Timed(self, self._calc),
            prerequisites_of_calc={self._msg.ticket()})

    def _calc(self, context, output) -> None:
        msg = self._msg.Eval(context)
        image = output.get_mutable_value()
        if msg.width == 0:
            image.resize(*self._size)
            image.mutable_data[:] = 0
            return
        rgba = DecodeImageToRgba(msg)
        image.resize(msg.width, msg.height)
        image.mutable_data[:] = rgba


class ImpedanceMismatchError(RuntimeError):
    """The controller commands a joint impedance the bridge does not send."""


@StationBlock
class ImpedanceCheck(LeafSystem):
    """Fails if the commanded stiffness or damping differs from the bridge's.

    Checked at the control rate; the message names the joint and both values.

    .. pydrake_system::

        name: ImpedanceCheck
        input_ports:
        - joint_stiffness
        - joint_damping
    """

    def __init__(self, stiffness: np.ndarray, damping: np.ndarray, period_s: float):
        super().__init__()
        self._expected = {"joint_stiffness": np.asarray(stiffness, float),
                          "joint_damping": np.asarray(damping, float)}
        self._exact = [v.tolist() for v in self._expected.values()]
        self._ports = {name: self.DeclareVectorInputPort(name, 7) for name in self._expected}
        self.DeclarePeriodicPublishEvent(period_s, 0.0, Timed(self, self._check))

    def _check(self, context) -> None:
        if [port.Eval(context).tolist() for port in self._ports.values()] == self._exact:
            return  # the usual case, bit for bit: nothing to compare
        for name, port in self._ports.items():
            got = port.Eval(context)
            bad = np.flatnonzero(~np.isclose(got, self._expected[name], rtol=1e-9, atol=1e-12))
            if bad.size:
                j = int(bad[0])
                raise ImpedanceMismatchError(
                    f"the controller commands {name}[{j}] = {got[j]:g} but the FRI bridge sends "
                    f"{self._expected[name][j]:g} (from the scenario's gains and robot fields)")


def MakeLcmStation(scenario: Scenario, lcm) -> Diagram:
    """Builds the LCM interface station (ports in this module's docstring).

    Args:
        scenario: A validated scenario; its ``hardware`` section names the
            channels.
        lcm: The DrakeLcmInterface shared with the bridge.

    Returns:
        The diagram "grinding_lcm_station"; its forced-publish command
        publisher is the subsystem "command_publisher".
    """
    h = scenario.hardware
    builder = DiagramBuilder()
    status_sub = builder.AddNamedSystem("status_subscriber", LcmSubscriberSystem(
        h.status_channel, StatusSerializer(), lcm))
    status = builder.AddNamedSystem("status_receiver", StatusReceiver())
    builder.Connect(status_sub.get_output_port(), status.get_input_port())
    for name, port in AddSelectors(builder, status.get_output_port(), STATUS_MEASUREMENTS,
                                   name="status_slices").items():
        builder.ExportOutput(port, name)

    ft_sub = builder.AddNamedSystem("ft_subscriber", LcmSubscriberSystem(
        h.ft_channel, WrenchSerializer(), lcm))
    ft = builder.AddNamedSystem("ft_receiver", ForceTorqueReceiver())
    builder.Connect(ft_sub.get_output_port(), ft.get_input_port())
    builder.ExportOutput(ft.get_output_port(), "ft_wrench_S")

    sender = builder.AddNamedSystem(
        "command_sender", IiwaCommandSender(7, IiwaControlMode.kPositionAndTorque))
    publisher = builder.AddNamedSystem("command_publisher", LcmPublisherSystem.Make(
        h.command_channel, lcmt_iiwa_command, lcm, use_cpp_serializer=True,
        publish_triggers={TriggerType.kForced}))
    builder.Connect(sender.get_output_port(), publisher.get_input_port())
    builder.ExportInput(sender.get_position_input_port(), "joint_position_command")
    builder.ExportInput(sender.get_torque_input_port(), "joint_torque_command")

    _, k, d = JointImpedanceCommands(scenario)
    check = builder.AddNamedSystem(
        "impedance_check", ImpedanceCheck(k, d, 1.0 / scenario.control.rate_hz))
    builder.ExportInput(check.GetInputPort("joint_stiffness"), "joint_stiffness")
    builder.ExportInput(check.GetInputPort("joint_damping"), "joint_damping")

    if scenario.camera.enabled:
        image_sub = builder.AddNamedSystem("camera_subscriber", LcmSubscriberSystem.Make(
            h.camera_channel, lcmt_image, lcm))
        to_rgba = builder.AddNamedSystem(
            "camera_decoder", LcmImageToRgba(scenario.camera.width, scenario.camera.height))
        builder.Connect(image_sub.get_output_port(), to_rgba.get_input_port())
        builder.ExportOutput(to_rgba.get_output_port(), "camera_rgb")

    diagram = builder.Build()
    diagram.set_name("grinding_lcm_station")
    return diagram
