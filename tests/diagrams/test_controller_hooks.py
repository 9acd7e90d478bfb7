"""The controller's runtime inputs (force target, path speed).

``TrajectoryGenerator``'s optional ``speed_scale`` and ``ForceLoop``'s optional
``F_final``: unconnected, the old law bit for bit; connected, the path's clock and the
force target follow them (against independent computations). Their export by the closed
loop: tests/diagrams/test_closed_loop.py; a user's force law:
tests/diagrams/test_smooth_controller.py.
"""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from grinding.control.force_loop import ForceCommand, ForceLoop, ForceReference
from grinding.control.trajectory import PathTrajectory, TrajectoryGenerator

RATE_HZ = 500.0
RAMP_S = 0.2


def _Path() -> PathTrajectory:
    return PathTrajectory([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0]], 0.02, 0.1, 2.0, [0.0, 0.0])


def _RunGenerator(speed_scale=None, declare=True, t_end=0.6):
    """r_d at each tick up to t_end, with ``speed_scale`` fixed (None: unconnected)."""
    path = _Path()
    dut = TrajectoryGenerator(path, RATE_HZ, hold_input=False, hold_ramp_s=RAMP_S,
                              speed_input=declare)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    if speed_scale is not None:
        dut.GetInputPort("speed_scale").FixValue(context, [speed_scale])
    simulator.Initialize()
    out = []
    for k in range(1, int(round(t_end * RATE_HZ)) + 1):
        simulator.AdvanceTo((k + 0.5) / RATE_HZ)  # holds the sample of tick k
        out.append(dut.GetOutputPort("r_d").Eval(context).copy())
    return path, np.array(out)


def test_speed_scale_unconnected_is_the_planned_path_bit_for_bit():
    _, plain = _RunGenerator(declare=False)
    _, unconnected = _RunGenerator(declare=True)
    _, one = _RunGenerator(speed_scale=1.0)
    np.testing.assert_array_equal(unconnected, plain)
    np.testing.assert_array_equal(one, plain)
    assert np.ptp(plain[:, 0]) > 0.005  # the path moved


def test_speed_scale_slows_the_path_clock_to_its_value():
    path, got = _RunGenerator(speed_scale=0.5)
    # Independently: s ramps from 1 to 0.5 at 1 / RAMP_S (over 0.1 s), then
    # holds; tau is the integral of s (exact for the piecewise-linear s).
    t_ramp = 0.5 * RAMP_S
    for k, r_d in enumerate(got, start=1):
        t = k / RATE_HZ
        tau = (t - t * t / (2 * RAMP_S) if t <= t_ramp
               else t_ramp - t_ramp**2 / (2 * RAMP_S) + 0.5 * (t - t_ramp))
        np.testing.assert_allclose(r_d, path.eval(tau)[0], atol=1e-12)
    _, full = _RunGenerator()
    assert got[-1, 0] < 0.75 * full[-1, 0]  # it really is slower


def test_speed_scale_never_runs_the_path_backward():
    _, got = _RunGenerator(speed_scale=-3.0, t_end=0.4)
    assert np.all(np.diff(got[:, 0]) >= 0.0)
    assert got[-1, 0] == pytest.approx(got[-2, 0], abs=1e-15)  # stopped


F_FINAL_N, W_S, F_0_N, K_PF, D_F = 80.0, 1.0, 5.0, 1.2, 100.0


def _Loop(target_input: bool, feedback: str = "eq7"):
    dut = ForceLoop(F_FINAL_N, W_S, F_0_N, K_PF, D_F, RATE_HZ, 0.2, feedback,
                    target_input=target_input)
    context = dut.CreateDefaultContext()
    for name, value in (("t_impact", 1.0), ("t_contact", 0.99), ("F_filtered", 70.0),
                        ("v_normal", 0.001)):
        dut.GetInputPort(name).FixValue(context, [value])
    return dut, context


def _Outputs(dut, context, t):
    context.SetTime(t)
    return [dut.GetOutputPort(name).Eval(context)[0] for name in ("F_d", "F_cmd")]


@pytest.mark.parametrize("feedback", ["eq7", "matched"])
def test_force_target_unconnected_is_the_constant_target(feedback):
    plain, plain_context = _Loop(False, feedback)
    dut, context = _Loop(True, feedback)
    assert dut.HasInputPort("F_final") and not plain.HasInputPort("F_final")
    for t in (0.5, 1.3, 2.5):
        assert _Outputs(dut, context, t) == _Outputs(plain, plain_context, t)


def test_force_target_connected_replaces_F_final():
    dut, context = _Loop(True)
    dut.GetInputPort("F_final").FixValue(context, [50.0])
    for t in (1.5, 2.5):  # on the ramp, then after it
        F_d = ForceReference(t, 1.0, 50.0, W_S, F_0_N)
        assert _Outputs(dut, context, t) == pytest.approx(
            [F_d, ForceCommand(F_d, 70.0, K_PF, D_F, 0.001)], abs=1e-12)
    assert _Outputs(dut, context, 2.5)[0] == pytest.approx(50.0)
    dut.GetInputPort("F_final").FixValue(context, [math.nan])  # not finite: the constant
    assert _Outputs(dut, context, 2.5)[0] == pytest.approx(F_FINAL_N)




# --- The force law hook -------------------------------------------------------












