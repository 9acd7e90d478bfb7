"""The baseline controllers' laws: what a user would pick instead of the smooth transition.

``grinding-bench`` compares the paper's controller (``smooth``) with three
controllers a user would otherwise run, on the same cell, path and force
target (``grinding.diagrams.baselines`` builds them from the blocks below and the
paper's own blocks):

- ``hard-switch``: classic hybrid position/force control (Raibert & Craig
  1981). The selection matrix flips from position to force control, S_f from
  0 to 1 in one tick, when the F/T sensor feels the contact
  (:class:`ContactSwitch`); afterwards the paper's force loop (Eq. 7, 13) and
  operational-space combiner (Eq. 1-6) run unchanged.
- ``impedance``: Cartesian impedance control of the wrist centre with a
  constant stiffness and damping, as ROS users run it (franka_example_controllers'
  cartesian_impedance_example_controller, cartesian_controllers):
  tau = J^T (K (r_ref - P) + D (r_ref_dot - V) + mu). It presses with a
  virtual setpoint that follows the path into the wall and stops
  F_final (1 / K + c) behind the wall face (:func:`WallClampedSetpoint`; c the
  contact's compliance, :func:`ContactCompliance`), so it holds F_final at
  steady state.
- ``admittance``: force-to-motion admittance control on a position-controlled
  arm (ros2_controllers' admittance_controller). Along the wall normal the
  reference is offset by x, M x'' + D x' = F_filtered - F_d
  (:func:`AdmittanceStep`, no spring: the force error is integrated away),
  and the positioning joints track joint setpoints that a damped
  least-squares resolved-rate step (:func:`DampedLeastSquaresStep`) computes
  from the offset reference, under a high joint stiffness of the KUKA
  joint-impedance mode.

Sign conventions are those of ``grinding.control.force_loop``: forces along the wall
normal are positive when the disc presses the wall; n_W is the wall's outward
normal (Pz, toward the robot).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem

from grinding.control.force_loop import ForceReference
from grinding.control.opspace import (
    DYNAMICS_LAYOUT,
    POSITIONING_JOINTS,
    OperationalBias,
    SaturateTorque,
    TaskSpaceInertia,
)
from grinding.control.vec3 import Inverse3
from grinding.framework.callback_times import Timed
from grinding.framework.selectors import AddSelectors, ExportLawWithMemory
from grinding.framework.tick_time import TickTime
from grinding.model.arm_model import DeclarePlantContext

# ``grinding-sim --controller NAME``: the paper's, then the baselines.
CONTROLLER_NAMES = ("smooth", "hard-switch", "impedance", "admittance")


# ---------------------------------------------------------------------------
# Pure laws.


def IsContactDetected(latched: bool, F_normal: float, threshold_N: float) -> bool:
    """The hard switch's contact latch: True from the first F_normal >= threshold on.

    Args:
        latched: Whether contact was already detected.
        F_normal: The normal force the switch watches [N] (NaN never detects).
        threshold_N: Detection threshold [N], > 0.

    Returns:
        The latch after this sample.
    """
    return bool(latched or F_normal >= threshold_N)  # NaN >= x is False.


def WallClampedSetpoint(
    r_d: np.ndarray, r_d_dot: np.ndarray, p_WP: np.ndarray, n_W: np.ndarray,
    L: float, depth_m: float, overtravel_m: float,
) -> tuple[np.ndarray, np.ndarray, float]:
    """The impedance's virtual setpoint: the path, ending ``depth_m`` behind the wall.

    The wrist centre lies ``L`` in front of the disc face along the normal, so
    the path's disc face is at s = n . (r_d - p_WP) - L from the wall plane
    (negative behind it; the path ends ``overtravel_m`` behind). In front of
    the wall the setpoint is the path. Behind it, s is stretched by
    g = max(1, depth_m / overtravel_m) (so a path that ends shallower than
    depth_m still ends at depth_m) and clamped at -depth_m: the setpoint
    follows the path at the path's speed (times g) into the wall and stops
    ``depth_m`` deep (``WallClampedReference``: F_final (1 / K + c), where the
    spring holds F_final). Where it is clamped its normal velocity is zero.

    Args:
        r_d, r_d_dot: The path of the wrist centre [m, m/s] (world frame).
        p_WP: A point of the wall face [m]; n_W its outward unit normal.
        L: Wrist centre to disc face along the normal [m].
        depth_m: Deepest setpoint behind the face [m], >= 0.
        overtravel_m: How far behind the face the path ends [m], >= 0
            (``task.approach_overtravel_m``; 0: no stretch).

    Returns:
        (r_ref, r_ref_dot, penetration): the setpoint, its velocity, and how
        far its disc face lies behind the wall face [m], in [0, depth_m].
    """
    r_d = np.asarray(r_d, float)
    r_d_dot = np.asarray(r_d_dot, float)
    n_W = np.asarray(n_W, float)
    s = float(n_W @ (r_d - p_WP)) - L
    if s >= 0.0:
        return r_d.copy(), r_d_dot.copy(), 0.0
    g = max(1.0, depth_m / overtravel_m) if overtravel_m > 0.0 else 1.0
    s_ref = max(g * s, -depth_m)
    r_ref = r_d + (s_ref - s) * n_W
    v_n = float(n_W @ r_d_dot)
    scale = 0.0 if g * s <= -depth_m else g
    r_ref_dot = r_d_dot + (scale - 1.0) * v_n * n_W
    return r_ref, r_ref_dot, -s_ref


def CartesianImpedanceForce(
    K: float, D: float, r_ref: np.ndarray, r_ref_dot: np.ndarray,
    P: np.ndarray, V: np.ndarray, mu: np.ndarray,
) -> np.ndarray:
    """h = K (r_ref - P) + D (r_ref_dot - V) + mu: constant-gain Cartesian impedance.

    Unlike Eq. 1 (Lambda S_v alpha_v), the spring and damper are not shaped by
    the task-space inertia: the closed loop behaves as the arm's own inertia
    on a constant spring, as in franka_example_controllers.

    Args:
        K: Translational stiffness [N/m]; D: damping [N.s/m].
        r_ref, r_ref_dot: Setpoint [m] and its velocity [m/s].
        P, V: Measured position [m] and velocity [m/s].
        mu: Coriolis and uncompensated gravity in task space [N] (Eq. 3-5).

    Returns:
        The task-space force h [N] (tau = J^T h, Eq. 6).
    """
    return K * (np.asarray(r_ref) - P) + D * (np.asarray(r_ref_dot) - V) + np.asarray(mu)


def AdmittanceStep(
    x: float, x_dot: float, F_error: float, M: float, D: float, dt: float
) -> tuple[float, float]:
    """One tick of M x'' + D x' = F_error (semi-implicit Euler).

    x_dot_{k+1} = x_dot_k + dt (F_error - D x_dot_k) / M, then
    x_{k+1} = x_k + dt x_dot_{k+1}; stable for D dt / M < 2.

    Args:
        x, x_dot: Offset along the wall normal [m] and its rate [m/s]
            (positive away from the wall).
        F_error: F_measured - F_d [N] (pressing too hard moves away).
        M: Virtual mass [kg], > 0. D: virtual damping [N.s/m], >= 0.
        dt: Tick [s], > 0.

    Returns:
        (x, x_dot) after the tick.
    """
    x_dot = x_dot + dt * (F_error - D * x_dot) / M
    return x + dt * x_dot, x_dot


def DampedLeastSquaresStep(J: np.ndarray, error: np.ndarray, damping: float) -> np.ndarray:
    """dq = J^T (J J^T + lambda^2 I)^-1 error: one resolved-rate (Newton) IK step.

    Args:
        J: m x n Jacobian of the point w.r.t. the joints [m/rad].
        error: m-vector, target minus current position [m].
        damping: lambda [m], >= 0 (0 is the pseudo-inverse; > 0 bounds the
            step near singularities).

    Returns:
        The n joint increments [rad].
    """
    J = np.asarray(J, float)
    A = J @ J.T + damping**2 * np.eye(J.shape[0])
    return J.T @ np.linalg.solve(A, np.asarray(error, float))


# ---------------------------------------------------------------------------
# Blocks. Each runs one Python callback per tick, answers the tick's inputs at
# once (no period added) and keeps what it remembers in a C++ memory of its
# own output; Selectors hand out the ports (both wired by
# grinding.framework.selectors.ExportLawWithMemory).

# ContactLatch's output: the ports, then its memory [latched (0/1), t_impact (0 before)].
_SWITCH_OUTPUTS = (("S_f", 1), ("S_v", 1), ("t_impact", 1), ("t_contact", 1), ("memory", 2))


class ContactLatch(LeafSystem):
    """ContactSwitch's law: the latch at the tick, from the tick's F_normal.

    .. pydrake_system::

        name: ContactLatch
        input_ports:
        - F_normal
        - last
        output_ports:
        - y
    """

    def __init__(self, contact_force_N: float, rate_hz: float):
        super().__init__()
        self._threshold = float(contact_force_N)
        self._rate = float(rate_hz)
        self._F = self.DeclareVectorInputPort("F_normal", 1)
        self._last = self.DeclareVectorInputPort("last", 2)
        self.DeclareVectorOutputPort(
            "y", sum(size for _, size in _SWITCH_OUTPUTS), Timed(self, self._calc),
            prerequisites_of_calc={self.all_input_ports_ticket(), self.time_ticket()})

    def _calc(self, context, out) -> None:
        latched, t_impact = self._last.Eval(context).tolist()
        if latched < 0.5 and IsContactDetected(False, float(self._F.Eval(context)[0]),
                                             self._threshold):
            latched, t_impact = 1.0, TickTime(context.get_time(), self._rate)
        t = t_impact if latched > 0.5 else math.inf
        out.get_mutable_value()[:] = (latched, 1.0 - latched, t, t, latched, t_impact)


class ContactSwitch(Diagram):
    """The hard switch: S_f = 0 until the F/T sensor feels contact, then 1.

    At each tick of ``rate_hz`` (offset 0), from the tick's F_normal: on the
    first tick where ``IsContactDetected(F_normal >= contact_force_N)`` the
    latch closes: S_f jumps to 1 and t_impact (= t_contact) is the tick's
    time; before, t_impact = t_contact = +inf. The outputs match
    ``TransitionSelector``'s so the paper's force loop and combiner run on
    it unchanged. The baselines that have no selection matrix use it only
    for the contact time. One Python callback per tick (:class:`ContactLatch`).

    .. pydrake_system::

        name: ContactSwitch
        input_ports:
        - F_normal
        output_ports:
        - S_f
        - S_v
        - t_impact
        - t_contact
    """

    def __init__(self, contact_force_N: float, rate_hz: float):
        """
        Args:
            contact_force_N: Force that means contact [N], > 0 (the smooth
                transition's ``transition.contact_force_N``, same signal).
            rate_hz: Update rate [Hz], > 0.
        """
        super().__init__()
        if not (math.isfinite(contact_force_N) and contact_force_N > 0.0):
            raise ValueError(f"contact_force_N must be > 0, got {contact_force_N}")
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        builder = DiagramBuilder()
        law = builder.AddNamedSystem("latch", ContactLatch(contact_force_N, rate_hz))
        ExportLawWithMemory(builder, law, _SWITCH_OUTPUTS, 1.0 / rate_hz)
        builder.BuildInto(self)


_REFERENCE_OUTPUTS = (("r_ref", 3), ("r_ref_dot", 3), ("F_d", 1))


class WallClampedSetpointLaw(LeafSystem):
    """WallClampedReference's law: [r_ref, r_ref_dot, F_d] from r_d, r_d_dot.

    .. pydrake_system::

        name: WallClampedSetpointLaw
        input_ports:
        - r_d
        - r_d_dot
        output_ports:
        - y
    """

    def __init__(self, p_WP, n_W, L, depth, overtravel, force_N):
        super().__init__()
        self._p_WP, self._n_W = np.array(p_WP, float), np.array(n_W, float)
        self._L, self._depth, self._overtravel = float(L), float(depth), float(overtravel)
        self._F = float(force_N)
        self._r = self.DeclareVectorInputPort("r_d", 3)
        self._r_dot = self.DeclareVectorInputPort("r_d_dot", 3)
        self.DeclareVectorOutputPort("y", 7, Timed(self, self._calc),
                                     prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context, out) -> None:
        r, r_dot, depth = WallClampedSetpoint(
            self._r.Eval(context), self._r_dot.Eval(context), self._p_WP, self._n_W,
            self._L, self._depth, self._overtravel)
        y = out.get_mutable_value()
        y[0:3] = r
        y[3:6] = r_dot
        y[6] = self._F * depth / self._depth


class WallClampedReference(Diagram):
    """The impedance's virtual setpoint (:func:`WallClampedSetpoint`) and its force.

    The depth is F_final (1 / K + c), c the contact's compliance
    (:func:`ContactCompliance`): at steady state the disc sinks F_final c
    into the wall and the spring K (depth - F_final c) presses F_final.
    ``F_d`` is that steady-state force for the setpoint's current depth,
    F_final x penetration / depth (F_final once the path has arrived). One
    Python callback per change of the path (:class:`WallClampedSetpointLaw`).

    .. pydrake_system::

        name: WallClampedReference
        input_ports:
        - r_d
        - r_d_dot
        output_ports:
        - r_ref
        - r_ref_dot
        - F_d
    """

    def __init__(self, p_WP: np.ndarray, n_W: np.ndarray, L: float, stiffness_N_per_m: float,
                 force_N: float, overtravel_m: float, compliance_m_per_N: float = 0.0):
        """
        Args:
            p_WP, n_W: A point of the wall face and its outward normal (world).
            L: Wrist centre to disc face [m].
            stiffness_N_per_m: The impedance's K [N/m], > 0.
            force_N: F_final [N].
            overtravel_m: How far behind the face the path ends [m].
            compliance_m_per_N: The contact's compliance c [m/N], >= 0.
        """
        super().__init__()
        depth = float(force_N) * (1.0 / float(stiffness_N_per_m) + float(compliance_m_per_N))
        builder = DiagramBuilder()
        law = builder.AddNamedSystem("law", WallClampedSetpointLaw(
            p_WP, n_W, L, depth, overtravel_m, force_N))
        for name in ("r_d", "r_d_dot"):
            builder.ExportInput(law.GetInputPort(name), name)
        for name, port in AddSelectors(builder, law.GetOutputPort("y"),
                                       _REFERENCE_OUTPUTS).items():
            builder.ExportOutput(port, name)
        builder.BuildInto(self)


class CartesianImpedanceLaw(LeafSystem):
    """CartesianImpedance's law: [tau (7), F_cmd] from the tick's inputs.

    .. pydrake_system::

        name: CartesianImpedanceLaw
        input_ports:
        - dynamics
        - r_ref
        - r_ref_dot
        - P_res
        - V_res
        output_ports:
        - y
    """

    def __init__(self, model, n_W: np.ndarray, stiffness_N_per_m: float,
                 damping_Ns_per_m: float):
        super().__init__()
        self._gravity = model.gravity_left
        self._limits = model.limits["effort"]
        self._idx = list(POSITIONING_JOINTS)
        self._others = [j for j in range(7) if j not in POSITIONING_JOINTS]
        self._n_W = np.array(n_W, float)
        self._K, self._D = float(stiffness_N_per_m), float(damping_Ns_per_m)
        self._ports = [self.DeclareVectorInputPort(name, size) for name, size in (
            ("dynamics", sum(size for _, size in DYNAMICS_LAYOUT)), ("r_ref", 3),
            ("r_ref_dot", 3), ("P_res", 3), ("V_res", 3))]
        self.DeclareVectorOutputPort("y", 8, Timed(self, self._calc),
                                     prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context, out) -> None:
        d, r, r_dot, P, V = (port.Eval(context) for port in self._ports)
        J, H, g = d[0:9].reshape(3, 3), d[9:18].reshape(3, 3), d[24:31]
        J_inv = Inverse3(J)
        mu = OperationalBias(J, TaskSpaceInertia(J, H, J_inv), d[18:21], d[21:24],
                             g[self._idx], J_inv)
        h = CartesianImpedanceForce(self._K, self._D, r, r_dot, P, V, mu)
        y = out.get_mutable_value()
        tau = np.zeros(7)
        tau[self._idx] = J.T @ h
        if self._gravity:  # the tool's weight on the joints the law does not drive
            tau[self._others] = g[self._others]
        y[0:7] = SaturateTorque(tau, self._limits)
        y[7] = -float(self._n_W @ (h - mu))


class CartesianImpedance(Diagram):
    """Constant-gain Cartesian impedance of the wrist centre, on the positioning joints.

    tau = J^T h with h = CartesianImpedanceForce(K, D, r_ref, r_ref_dot,
    P_res, V_res, mu), mu the Coriolis term (and the tool's gravity if the KUKA
    controller lacks its load data) of Eq. 3-5, from ``dynamics``
    (ArmKinematics's, computed once per tick). Zero on E1 and the wrist,
    saturated at the joint torque limits, like ``OperationalSpaceCombiner``.
    ``F_cmd`` is the commanded force along the pressing direction, -n . h
    without mu. One Python callback per tick (:class:`CartesianImpedanceLaw`).

    .. pydrake_system::

        name: CartesianImpedance
        input_ports:
        - dynamics
        - r_ref
        - r_ref_dot
        - P_res
        - V_res
        output_ports:
        - tau
        - F_cmd
    """

    def __init__(self, model, n_W: np.ndarray, stiffness_N_per_m: float,
                 damping_Ns_per_m: float):
        """
        Args:
            model: The controller's arm model (``grinding.model.arm_model.ArmModel``).
            n_W: The wall's outward normal (world).
            stiffness_N_per_m: K [N/m], > 0. damping_Ns_per_m: D [N.s/m], >= 0.
        """
        super().__init__()
        builder = DiagramBuilder()
        law = builder.AddNamedSystem("law", CartesianImpedanceLaw(
            model, n_W, stiffness_N_per_m, damping_Ns_per_m))
        for name in ("dynamics", "r_ref", "r_ref_dot", "P_res", "V_res"):
            builder.ExportInput(law.GetInputPort(name), name)
        for name, port in AddSelectors(builder, law.GetOutputPort("y"),
                                       (("tau", 7), ("F_cmd", 1))).items():
            builder.ExportOutput(port, name)
        builder.BuildInto(self)


# NormalAdmittanceLaw's output: the ports, then its memory [x [m], x_dot [m/s], F_d [N]].
_ADMITTANCE_OUTPUTS = (("r_ref", 3), ("F_d", 1), ("F_cmd", 1), ("memory", 3))


class NormalAdmittanceLaw(LeafSystem):
    """NormalAdmittance's law: one admittance step at the tick, from the tick's force.

    .. pydrake_system::

        name: NormalAdmittanceLaw
        input_ports:
        - r_d
        - F_filtered
        - t_impact
        - last
        output_ports:
        - y
    """

    def __init__(self, n_W, M, D, F_final, w, F_0, rate_hz):
        super().__init__()
        self._n_W = np.array(n_W, float)
        self._M, self._D = float(M), float(D)
        self._F_final, self._w, self._F_0 = float(F_final), float(w), float(F_0)
        self._rate = float(rate_hz)
        self._dt = 1.0 / self._rate
        self._r = self.DeclareVectorInputPort("r_d", 3)
        self._F = self.DeclareVectorInputPort("F_filtered", 1)
        self._t_impact = self.DeclareVectorInputPort("t_impact", 1)
        self._last = self.DeclareVectorInputPort("last", 3)
        self.DeclareVectorOutputPort(
            "y", sum(size for _, size in _ADMITTANCE_OUTPUTS), Timed(self, self._calc),
            prerequisites_of_calc={self.all_input_ports_ticket(), self.time_ticket()})

    def _calc(self, context, out) -> None:
        x, x_dot, F_d = self._last.Eval(context).tolist()
        F = float(self._F.Eval(context)[0])
        if math.isfinite(F):  # a non-finite force holds the state
            t_impact = float(self._t_impact.Eval(context)[0])
            F_d = ForceReference(TickTime(context.get_time(), self._rate),
                                 math.inf if math.isnan(t_impact) else t_impact,
                                 self._F_final, self._w, self._F_0)
            x, x_dot = AdmittanceStep(x, x_dot, F - F_d, self._M, self._D, self._dt)
        y = out.get_mutable_value()
        y[0:3] = self._r.Eval(context) + x * self._n_W
        y[3:] = (F_d, F_d, x, x_dot, F_d)


class NormalAdmittance(Diagram):
    """Admittance along the wall normal: the reference yields to the force error.

    Each tick at t_k, from the tick's inputs: F_d = ForceReference(t_k,
    t_impact, ...) (Eq. 13, the paper's ramp from the detected contact on),
    then (x, x_dot) = AdmittanceStep(x, x_dot, F_filtered - F_d, M, D, dt),
    and the reference is r_ref = r_d + x n (x > 0 away from the wall). A
    non-finite F_filtered holds the state. ``F_cmd`` reports F_d: the force
    the admittance regulates to (it commands motion, not force). One Python
    callback per tick (:class:`NormalAdmittanceLaw`), its state [x, x_dot,
    F_d] in a C++ memory of its output.

    .. pydrake_system::

        name: NormalAdmittance
        input_ports:
        - r_d
        - F_filtered
        - t_impact
        output_ports:
        - r_ref
        - F_d
        - F_cmd
    """

    def __init__(self, n_W: np.ndarray, mass_kg: float, damping_Ns_per_m: float,
                 F_final: float, w: float, F_0: float, rate_hz: float):
        """
        Args:
            n_W: The wall's outward normal (world).
            mass_kg: M [kg], > 0. damping_Ns_per_m: D [N.s/m], >= 0.
            F_final, w, F_0: Eq. 13's final force [N], ramp time [s], initial force [N].
            rate_hz: Update rate [Hz], > 0.
        """
        super().__init__()
        M, D, dt = float(mass_kg), float(damping_Ns_per_m), 1.0 / float(rate_hz)
        if not (M > 0 and D >= 0 and D * dt / M < 2.0):
            raise ValueError(
                f"admittance M={mass_kg} kg, D={damping_Ns_per_m} N.s/m is unstable at "
                f"{rate_hz} Hz (needs D dt / M < 2)")
        builder = DiagramBuilder()
        law = builder.AddNamedSystem("law", NormalAdmittanceLaw(
            n_W, M, D, F_final, w, F_0, rate_hz))
        ExportLawWithMemory(builder, law, _ADMITTANCE_OUTPUTS, dt)
        builder.BuildInto(self)


class ResolvedRateStep(LeafSystem):
    """ResolvedRateIK's law: one damped least-squares step at the tick, toward r_ref.

    ``last`` is the previous tick's q_cmd (ResolvedRateIK's memory). The
    plant context is a cache entry of the block's own Context.

    .. pydrake_system::

        name: ResolvedRateStep
        input_ports:
        - r_ref
        - last
        output_ports:
        - q_cmd
    """

    def __init__(self, model, damping_m: float):
        super().__init__()
        self._plant = model.plant
        self._wrist = model.handles.wrist_frame
        self._q0 = model.q0.copy()
        self._idx = list(POSITIONING_JOINTS)
        self._damping = float(damping_m)
        self._plant_context = DeclarePlantContext(self, model.plant)
        self._r = self.DeclareVectorInputPort("r_ref", 3)
        self._last = self.DeclareVectorInputPort("last", 3)
        self.DeclareVectorOutputPort("q_cmd", 3, Timed(self, self._calc),
                                     prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context, out) -> None:
        q_cmd = self._last.Eval(context)
        plant, pc = self._plant, self._plant_context.Eval(context)
        q = self._q0.copy()
        q[self._idx] = q_cmd
        plant.SetPositions(pc, q)
        world = plant.world_frame()
        p = plant.CalcRelativeTransform(pc, world, self._wrist).translation()
        J = plant.CalcJacobianTranslationalVelocity(
            pc, JacobianWrtVariable.kV, self._wrist, np.zeros(3), world, world)[:, self._idx]
        out.SetFromVector(q_cmd + DampedLeastSquaresStep(J, self._r.Eval(context) - p,
                                                         self._damping))


class ResolvedRateIK(Diagram):
    """Joint setpoints of the positioning joints that put the wrist centre on r_ref.

    A position-controlled arm's inverse kinematics: each tick the commanded
    joints q_cmd (from the initial pose) take one damped least-squares step
    toward the tick's reference, q_cmd += DampedLeastSquaresStep(J(q_cmd),
    r_ref - p_wrist(q_cmd), damping), on joints 1, 2, 4 (E1 and the wrist
    keep their initial angles in this model; the wrist centre does not
    depend on joints 5-7). One Python callback per tick
    (:class:`ResolvedRateStep`, on the controller's arm model); q_cmd is
    remembered by a C++ memory (``ExportLawWithMemory``).

    .. pydrake_system::

        name: ResolvedRateIK
        input_ports:
        - r_ref
        output_ports:
        - q_cmd
    """

    def __init__(self, model, damping_m: float, rate_hz: float):
        """
        Args:
            model: The controller's arm model (its initial pose q0).
            damping_m: The DLS damping lambda [m], >= 0.
            rate_hz: Update rate [Hz], > 0.
        """
        super().__init__()
        builder = DiagramBuilder()
        law = builder.AddNamedSystem("step", ResolvedRateStep(model, damping_m))
        ExportLawWithMemory(builder, law, None, 1.0 / rate_hz,
                            initial=model.q0[list(POSITIONING_JOINTS)])
        builder.BuildInto(self)
