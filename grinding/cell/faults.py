"""Fault injection: ``grinding-sim --fault KIND[:param=value,...]``.

Each fault acts for a time window, ``start_s`` to ``start_s + duration_s``
(simulated time), at the place where it would happen on the real cell:

Between the station and the controller (the sensors):

- ``ft_spikes``: single-sample outliers of +-``magnitude_N`` on the F/T
  force along the tool axis (Sz), every ``period_s``, alternating in sign and
  in the sample's parity (so both the 1 kHz filter and the 500 Hz ticks see
  them);
- ``ft_dropout``: the F/T reading frozen at its last value;
- ``ft_drift``: a bias on the Sz force growing at ``rate_N_per_s`` during
  the window, kept afterwards (positive, the default: the measured normal
  force reads low, so the force loop presses harder than it thinks);
- ``measurement_nan``: NaN in one measurement (``signal``: q, v or ft);
- ``marker_lost``: the camera image without the marker (uniform grey);
  needs ``--distance camera``.

In the controller's model: ``camera_offset``, a wrong extrinsic calibration
(the camera-to-disc distance d off, so the camera's D_wall reads
``offset_m`` too far; negative: too near); needs ``--distance camera``.

In the cell: ``wall_bump``, the wall displaced toward the tool by
``depth_m`` (ramped over ``rise_s``, held, ramped back); ``wall_hole``, the
wall's face recessed by ``depth_m`` from ``start_s`` on (a hole under the
disc: the contact, and so the process force, suddenly gone; it has a bottom,
and it does not close again); ``spindle_stall``, the grinding's tangential
force x ``factor``.

Between the controller and the station: ``command_delay``, every command
``ticks`` control periods late.

The cell's faults are forces on the tool (:class:`grinding.cell.process_force.GrindingProcess`'s
``fault`` input, fed by :class:`FaultSchedule`): the wall's face displaced by
delta toward the tool (negative: recessed) makes the contact force k max(0,
pen + delta), pen = F / k the disc's depth in the wall (or minus its gap
before contact), k = 1 / ContactCompliance: Drake's compliant box has a
pressure exactly linear in the depth, so that is the force of the displaced
wall (:func:`DisplacedWallForce`). Metrics and the log see the resulting
force as the contact force. The correction uses the plant's contact results
of the previous step, so a disc moving into a recess at speed v keeps a small
drag, k v dt (about 12 N at 50 mm/s with the 1 ms step): the F/T feels it,
the true contact force is zero.

Defaults (``FAULT_KINDS``) put each fault where it matters on the default
scenario (``Paper``: contact at about 6.3 s, the path on the wall from about
7.8 s): the sensor and cell faults at 9 s, while grinding; ``marker_lost``
at 3 s, during the approach (``camera_offset`` acts throughout).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from grinding.config import Scenario, ScenarioError


class FaultError(ScenarioError):
    """A ``--fault`` specification is invalid; the message names the kind or parameter."""


@dataclass(frozen=True)
class FaultKind:
    """A kind of fault: where it acts, its parameters and their defaults."""

    name: str
    layer: str  # "measurement", "image", "controller", "station" or "command"
    summary: str
    defaults: dict = field(default_factory=dict)
    needs_camera: bool = False


_WINDOW = {"start_s": 9.0, "duration_s": 2.0}
FAULT_KINDS = {k.name: k for k in (
    FaultKind("ft_spikes", "measurement", "single-sample F/T outliers of +-magnitude_N",
              {**_WINDOW, "magnitude_N": 500.0, "period_s": 0.1}),
    FaultKind("ft_dropout", "measurement", "the F/T reading frozen",
              {**_WINDOW, "duration_s": 0.5}),
    FaultKind("ft_drift", "measurement", "F/T bias drifting at rate_N_per_s",
              {**_WINDOW, "duration_s": 6.0, "rate_N_per_s": 10.0}),
    FaultKind("measurement_nan", "measurement", "NaN in one measurement (signal: q, v, ft)",
              {**_WINDOW, "duration_s": 0.1, "signal": "ft"}),
    FaultKind("marker_lost", "image", "the camera image without the marker",
              {"start_s": 3.0, "duration_s": 1.0}, needs_camera=True),
    FaultKind("camera_offset", "controller", "the camera's D_wall offset_m off (extrinsics)",
              {"offset_m": -0.003}, needs_camera=True),
    FaultKind("wall_bump", "station", "the wall displaced toward the tool by depth_m",
              {**_WINDOW, "duration_s": 0.5, "depth_m": 0.002, "rise_s": 0.05}),
    FaultKind("wall_hole", "station", "a hole in the wall: the face recessed by depth_m",
              {"start_s": 9.0, "depth_m": 0.03}),
    FaultKind("command_delay", "command", "commands delayed by ticks control periods",
              {**_WINDOW, "ticks": 5}),
    FaultKind("spindle_stall", "station", "tangential (process) force x factor",
              {**_WINDOW, "factor": 3.0}),
)}
FAULT_NAMES = tuple(FAULT_KINDS)
NAN_SIGNALS = ("q", "v", "ft")


@dataclass(frozen=True)
class Fault:
    """One fault to inject: its kind and its parameters (defaults filled in)."""

    kind: str
    params: dict

    @property
    def start_s(self) -> float:
        """When it starts [s] (0 for a fault that acts throughout)."""
        return float(self.params.get("start_s", 0.0))

    @property
    def end_s(self) -> float:
        """When it ends [s] (inf for a fault that acts throughout)."""
        if "duration_s" not in self.params:
            return math.inf
        return self.start_s + float(self.params["duration_s"])

    def IsActive(self, t: float) -> bool:
        """Whether it acts at time t [s]."""
        return self.start_s <= t < self.end_s

    def Describe(self) -> str:
        """``kind:param=value,...`` with every parameter."""
        return self.kind + ":" + ",".join(f"{k}={v}" for k, v in self.params.items())

    @property
    def layer(self) -> str:
        """Where it acts (see FAULT_KINDS)."""
        return FAULT_KINDS[self.kind].layer


def ParseFault(text: str) -> Fault:
    """A Fault from ``KIND[:param=value,...]``.

    Raises:
        FaultError: An unknown kind or parameter, or a value that is not a
            number (or, for ``signal``, not one of q, v, ft); the message is
            one line naming it.
    """
    kind, _, rest = str(text).strip().partition(":")
    kind = kind.strip()
    if kind not in FAULT_KINDS:
        raise FaultError(f"--fault '{text}': unknown fault '{kind}' "
                         f"(known: {', '.join(FAULT_NAMES)})")
    params = dict(FAULT_KINDS[kind].defaults)
    for item in filter(None, (p.strip() for p in rest.split(","))):
        name, eq, value = item.partition("=")
        name = name.strip()
        if not eq:
            raise FaultError(f"--fault '{text}': expected param=value, got '{item}'")
        if name not in params:
            known = ", ".join(params) or "none"
            raise FaultError(f"--fault '{text}': unknown parameter '{name}' of {kind} "
                             f"(known: {known})")
        if isinstance(params[name], str):
            params[name] = value.strip()
            continue
        try:
            number = float(value)
        except ValueError:
            raise FaultError(f"--fault '{text}': {kind}.{name} must be a number, "
                             f"got '{value.strip()}'") from None
        params[name] = int(number) if isinstance(params[name], int) and number.is_integer() \
            else number
    fault = Fault(kind, params)
    _CheckParams(fault, text)
    return fault


def _CheckParams(fault: Fault, text: str) -> None:
    p = fault.params

    def need(ok: bool, name: str, what: str) -> None:
        if not ok:
            raise FaultError(f"--fault '{text}': {fault.kind}.{name} {what}, got {p[name]}")

    for name, value in p.items():
        if not isinstance(value, str):
            need(math.isfinite(value), name, "must be finite")
    for name in ("start_s",):
        if name in p:
            need(p[name] >= 0, name, "must be >= 0")
    for name in ("duration_s", "magnitude_N", "period_s", "depth_m", "rise_s", "factor"):
        if name in p:
            need(p[name] > 0, name, "must be > 0")
    if "ticks" in p:
        need(isinstance(p["ticks"], int) and p["ticks"] >= 1, "ticks", "must be an integer >= 1")
    if "signal" in p:
        need(p["signal"] in NAN_SIGNALS, "signal", f"must be one of {', '.join(NAN_SIGNALS)}")
    if "offset_m" in p:
        need(abs(p["offset_m"]) < 0.05, "offset_m", "must be within +-0.05 m")


def CheckFaults(faults, scenario: Scenario, distance: str, controller: str = "smooth") -> None:
    """Raises FaultError unless the faults fit the run (camera, timing, duplicates)."""
    seen = set()
    period = 1.0 / scenario.control.rate_hz
    for f in faults:
        if f.kind in seen:
            raise FaultError(f"--fault {f.kind}: given twice")
        seen.add(f.kind)
        if FAULT_KINDS[f.kind].needs_camera and distance != "camera":
            raise FaultError(f"--fault {f.kind}: needs the camera distance (--distance camera)")
        if f.kind == "camera_offset" and scenario.camera.d_m - f.params["offset_m"] <= 0:
            raise FaultError(f"--fault {f.kind}: offset_m {f.params['offset_m']} puts the "
                             f"camera in front of the disc (camera.d_m {scenario.camera.d_m})")
        if f.kind == "command_delay" and f.start_s < f.params["ticks"] * period:
            raise FaultError(f"--fault {f.kind}: start_s must be >= ticks control periods "
                             f"({f.params['ticks'] * period} s)")


def ControllerScenario(scenario: Scenario, faults) -> Scenario:
    """The scenario the controller believes: the true one, less what a fault falsifies."""
    import copy

    offset = next((f.params["offset_m"] for f in faults if f.kind == "camera_offset"), None)
    if offset is None:
        return scenario
    believed = copy.deepcopy(scenario)
    # D_wall = n.p_disc - c with c measured from the camera's believed pose: a
    # camera believed delta farther back (d + delta) puts the wall delta
    # farther back too, so D_wall reads delta nearer.
    believed.camera.d_m = scenario.camera.d_m - offset
    return believed


# ---------------------------------------------------------------------------
# The profiles, as plain functions.


def SpikeAt(sample: int, start_sample: int, period_samples: int, end_sample: int) -> float:
    """The spike's sign (+1, -1) on F/T sample ``sample``, or 0.

    Spike n sits on sample start + n period + (n mod 2): alternating in sign
    and in parity (the 500 Hz ticks read every other 1 kHz sample).
    """
    if sample < start_sample or sample >= end_sample or period_samples < 1:
        return 0.0
    n, r = divmod(sample - start_sample, period_samples)
    if r != n % 2:
        return 0.0
    return 1.0 if n % 2 == 0 else -1.0


def HeldSample(t: float, rate_hz: float) -> int:
    """Index of the sensor sample a reader sees at time t: k for t in (k/rate, (k+1)/rate]."""
    return int(math.ceil(t * rate_hz - 1e-6)) - 1


def DriftBias(t: float, start_s: float, end_s: float, rate_N_per_s: float) -> float:
    """The drifting bias [N]: 0 before start, growing at the rate, kept after the end."""
    return rate_N_per_s * (min(t, end_s) - start_s) if t >= start_s else 0.0


def BumpDepth(t: float, start_s: float, duration_s: float, depth_m: float, rise_s: float
              ) -> float:
    """The wall's displacement toward the tool [m]: ramps up over rise_s, holds, ramps down."""
    if t <= start_s:
        return 0.0
    up = min(1.0, (t - start_s) / rise_s)
    down = min(1.0, max(0.0, (start_s + duration_s + rise_s - t) / rise_s))
    return depth_m * min(up, down)


def DisplacedWallForce(N: float, gap_m: float, shift_m: float, k_N_per_m: float) -> float:
    """The change of the normal force [N] when the wall's face moves ``shift_m`` toward the disc.

    The linear pressure field gives F = k max(0, pen) for a disc pen deep in
    the face (pen = N / k in contact, -gap before); the moved face gives
    k max(0, pen + shift). Negative shifts (a recess) take force away, down
    to none.
    """
    if shift_m == 0.0:
        return 0.0
    pen = N / k_N_per_m if N > 0.0 else -max(gap_m, 0.0)
    return k_N_per_m * max(0.0, pen + shift_m) - max(N, 0.0)


# ---------------------------------------------------------------------------
# The systems.


class MeasurementFaults(LeafSystem):
    """The measurements on their way to the controller, with the sensor faults.

    Pass-through (feed-through) except in the faults' windows: ``ft_spikes``
    (:func:`SpikeAt` on the sample held at t, :func:`HeldSample`),
    ``ft_dropout`` (the last F/T value sampled before the window, kept in the
    discrete state at the sensor's rate), ``ft_drift`` (:func:`DriftBias` on
    the Sz force), ``measurement_nan``.

    .. pydrake_system::

        name: MeasurementFaults
        input_ports:
        - joint_position_measured
        - joint_velocity_estimated
        - ft_wrench_S
        output_ports:
        - joint_position_measured
        - joint_velocity_estimated
        - ft_wrench_S
    """

    def __init__(self, faults, ft_rate_hz: float):
        super().__init__()
        self._faults = {f.kind: f for f in faults if f.layer == "measurement"}
        self._rate = float(ft_rate_hz)
        self._q = self.DeclareVectorInputPort("joint_position_measured", 7)
        self._v = self.DeclareVectorInputPort("joint_velocity_estimated", 7)
        self._ft = self.DeclareVectorInputPort("ft_wrench_S", 6)
        self._last = self.DeclareDiscreteState(6)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / ft_rate_hz, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        for name, port, signal in (("joint_position_measured", self._q, "q"),
                                   ("joint_velocity_estimated", self._v, "v")):
            self.DeclareVectorOutputPort(
                name, 7, lambda c, o, port=port, signal=signal: o.SetFromVector(
                    self._nan(c, port.Eval(c), signal)))
        self.DeclareVectorOutputPort("ft_wrench_S", 6, self._CalcFt)

    def _nan(self, context, value, signal: str):
        f = self._faults.get("measurement_nan")
        if f is not None and f.params["signal"] == signal and f.IsActive(context.get_time()):
            return np.full(len(value), np.nan)
        return value

    def _sample(self, context, discrete_state) -> None:
        f = self._faults.get("ft_dropout")
        if f is None or not f.IsActive(context.get_time()):
            discrete_state.get_mutable_vector(self._last).SetFromVector(self._ft.Eval(context))

    def _CalcFt(self, context, output: BasicVector) -> None:
        t = context.get_time()
        wrench = np.array(self._ft.Eval(context), float)
        f = self._faults.get("ft_dropout")
        if f is not None and f.IsActive(t):
            wrench = np.array(context.get_discrete_state(self._last).get_value(), float)
        f = self._faults.get("ft_spikes")
        if f is not None:
            rate = self._rate
            sign = SpikeAt(HeldSample(t, rate), round(f.start_s * rate),
                           max(1, round(f.params["period_s"] * rate)), round(f.end_s * rate))
            wrench[5] += sign * f.params["magnitude_N"]
        f = self._faults.get("ft_drift")
        if f is not None:
            wrench[5] += DriftBias(t, f.start_s, f.end_s, f.params["rate_N_per_s"])
        output.SetFromVector(self._nan(context, wrench, "ft"))


class CommandDelay(LeafSystem):
    """The four joint commands, ``ticks`` control periods late during the fault's window.

    A ring of the last ``ticks`` commands is sampled at the control rate;
    in the window the output is its oldest entry (the command of ``ticks``
    periods ago), outside it the input (feed-through).

    .. pydrake_system::

        name: CommandDelay
        input_ports:
        - joint_position_command
        - joint_torque_command
        - joint_stiffness
        - joint_damping
        output_ports:
        - joint_position_command
        - joint_torque_command
        - joint_stiffness
        - joint_damping
    """

    NAMES = ("joint_position_command", "joint_torque_command", "joint_stiffness",
             "joint_damping")

    def __init__(self, fault: Fault, rate_hz: float):
        super().__init__()
        self._fault = fault
        self._ticks = int(fault.params["ticks"])
        self._inputs = [self.DeclareVectorInputPort(n, 7) for n in self.NAMES]
        self._ring = self.DeclareDiscreteState(np.zeros(28 * self._ticks))
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate_hz, 0.0, self._update)
        for i, name in enumerate(self.NAMES):
            self.DeclareVectorOutputPort(
                name, 7, lambda c, o, i=i: o.SetFromVector(self._calc(c, i)))

    def _update(self, context, discrete_state) -> None:
        ring = context.get_discrete_state(self._ring).get_value().reshape(self._ticks, 28)
        now = np.concatenate([p.Eval(context) for p in self._inputs])
        discrete_state.get_mutable_vector(self._ring).SetFromVector(
            np.vstack([ring[1:], now]).ravel())

    def _calc(self, context, i: int) -> np.ndarray:
        if not self._fault.IsActive(context.get_time()):
            return self._inputs[i].Eval(context)
        oldest = context.get_discrete_state(self._ring).get_value()[:28]
        return oldest[7 * i:7 * i + 7]


class ImageFault(LeafSystem):
    """The camera image, or a uniform grey one (no marker) in ``marker_lost``'s window.

    .. pydrake_system::

        name: ImageFault
        input_ports:
        - camera_rgb
        output_ports:
        - camera_rgb
    """

    def __init__(self, fault: Fault, width: int, height: int):
        super().__init__()
        self._fault = fault
        self._input = self.DeclareAbstractInputPort("camera_rgb",
                                                    Value(ImageRgba8U(width, height)))
        self.DeclareAbstractOutputPort("camera_rgb", lambda: Value(ImageRgba8U(width, height)),
                                       self._calc)

    def _calc(self, context, output) -> None:
        image = self._input.Eval(context)
        out = output.get_mutable_value()
        out.resize(image.width(), image.height())
        if self._fault.IsActive(context.get_time()):
            out.mutable_data[:] = 128
            out.mutable_data[:, :, 3] = 255
        else:
            out.mutable_data[:] = image.data


class FaultSchedule(LeafSystem):
    """The cell's faults over time, for GrindingProcess's ``fault`` input.

    Output ``fault``: [the wall face's displacement toward the tool [m]
    (negative: recessed), process-force factor [-]] (:func:`StationFaultValues`).

    .. pydrake_system::

        name: FaultSchedule
        output_ports:
        - fault
    """

    def __init__(self, faults):
        super().__init__()
        self._faults = {f.kind: f for f in faults if f.layer == "station"}
        self.DeclareVectorOutputPort("fault", 2, self._calc,
                                     prerequisites_of_calc={self.time_ticket()})

    def _calc(self, context, output: BasicVector) -> None:
        output.SetFromVector(StationFaultValues(self._faults.values(), context.get_time()))


def StationFaultValues(faults, t: float) -> np.ndarray:
    """[the face's displacement toward the tool [m], process-force factor] at time t."""
    value = np.array([0.0, 1.0])
    for f in faults:
        p = f.params
        if f.kind == "wall_bump":
            value[0] += BumpDepth(t, f.start_s, p["duration_s"], p["depth_m"], p["rise_s"])
        elif f.kind == "wall_hole" and f.IsActive(t):
            value[0] -= p["depth_m"]
        elif f.kind == "spindle_stall" and f.IsActive(t):
            value[1] = p["factor"]
    return value
