"""Tests of the smooth position-to-force transition (Eq. 9-12), grinding.control.transition."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator

from grinding.control.transition import (
    ForceSelection,
    TransitionRate,
    TransitionSelector,
    VelocitySelection,
)

# The scenario's defaults: S_f_final [-], D_final [m], D_initial [m].
S_F_FINAL, D_FINAL, D_INITIAL = 0.01, 0.0005, 0.05
CONTACT_FORCE_N = 5.0
RATE_HZ = 500.0
PERIOD_S = 1.0 / RATE_HZ


def _Sf(D):
    return ForceSelection(D, S_F_FINAL, D_FINAL, D_INITIAL)


def test_boundary_values():
    assert _Sf(D_INITIAL) == pytest.approx(S_F_FINAL, rel=1e-12)
    assert _Sf(D_FINAL) == 1.0
    for D in [D_FINAL - 1e-6, 0.0, -0.01, -1.0]:
        assert _Sf(D) == 1.0


def test_continuity_at_range_ends():
    # |dS_f/dD| <= |ln S_f_final| / (D_initial - D_final) on the range: a jump
    # would exceed this Lipschitz bound times the step h.
    slope = abs(math.log(S_F_FINAL)) / (D_INITIAL - D_FINAL)
    for h in [1e-6, 1e-9, 1e-12]:
        tol = 2.0 * slope * h
        # Left and right limits at D_final: both 1.
        assert _Sf(D_FINAL - h) == pytest.approx(1.0, abs=tol)
        assert _Sf(D_FINAL + h) == pytest.approx(1.0, abs=tol)
        # Left and right limits at D_initial: both S_f_final.
        assert _Sf(D_INITIAL - h) == pytest.approx(S_F_FINAL, abs=tol)
        assert _Sf(D_INITIAL + h) == pytest.approx(S_F_FINAL, abs=tol)


def test_strictly_decreasing_beyond_D_final():
    D = np.linspace(D_FINAL, 4 * D_INITIAL, 2001)
    S = np.array([_Sf(d) for d in D])
    assert np.all(np.diff(S) < 0.0)
    # Beyond D_initial the exponential continues below S_f_final, toward 0.
    assert np.all(S[D > D_INITIAL] < S_F_FINAL)
    assert _Sf(1.0) < 1e-30


def test_selections_sum_to_one():
    for D in np.linspace(-0.01, 0.2, 57):
        S_f = _Sf(D)
        assert S_f + VelocitySelection(S_f) == pytest.approx(1.0, abs=1e-15)
    assert VelocitySelection(1.0) == 0.0
    assert VelocitySelection(0.25) == 0.75


@pytest.mark.parametrize(
    "S_f_final, D_final, D_initial",
    [(0.01, 0.0005, 0.05), (0.1, 0.0, 0.02), (1e-4, 0.01, 0.3)],
)
def test_against_exponential_through_both_boundary_conditions(
    S_f_final, D_final, D_initial
):
    # S_f = exp(a + b D) with S_f(D_final) = 1 and S_f(D_initial) = S_f_final:
    # two linear equations in (a, b) on ln S_f, solved from scratch.
    A = np.array([[1.0, D_final], [1.0, D_initial]])
    a, b = np.linalg.solve(A, np.array([0.0, math.log(S_f_final)]))
    assert b < 0.0
    assert TransitionRate(S_f_final, D_final, D_initial) == pytest.approx(b)
    for D in np.linspace(D_final, 2 * D_initial, 41):
        expected = math.exp(a + b * D)
        assert ForceSelection(D, S_f_final, D_final, D_initial) == pytest.approx(
            expected, rel=1e-9
        )


@pytest.mark.parametrize(
    "D_wall, S_f_final, D_final, D_initial, name",
    [
        (0.01, 0.0, D_FINAL, D_INITIAL, "S_f_final"),
        (0.01, 1.0, D_FINAL, D_INITIAL, "S_f_final"),
        (0.01, -0.5, D_FINAL, D_INITIAL, "S_f_final"),
        (0.01, math.nan, D_FINAL, D_INITIAL, "S_f_final"),
        (0.01, S_F_FINAL, -1e-3, D_INITIAL, "D_final"),
        (0.01, S_F_FINAL, math.nan, D_INITIAL, "D_final"),
        (0.01, S_F_FINAL, D_INITIAL, D_INITIAL, "D_initial"),
        (0.01, S_F_FINAL, D_FINAL, 0.0, "D_initial"),
        (0.01, S_F_FINAL, D_FINAL, math.inf, "D_initial"),
        (math.nan, S_F_FINAL, D_FINAL, D_INITIAL, "D_wall"),
        (math.inf, S_F_FINAL, D_FINAL, D_INITIAL, "D_wall"),
    ],
)
def test_invalid_arguments_name_the_field(D_wall, S_f_final, D_final, D_initial, name):
    with pytest.raises(ValueError, match=name):
        ForceSelection(D_wall, S_f_final, D_final, D_initial)


@given(
    S_f_final=st.floats(1e-12, 1.0 - 1e-9),
    D_final=st.floats(0.0, 1.0),
    length=st.floats(1e-6, 1.0),
    D_wall=st.floats(-10.0, 10.0),
)
def test_property_in_unit_interval(S_f_final, D_final, length, D_wall):
    D_initial = D_final + length
    S_f = ForceSelection(D_wall, S_f_final, D_final, D_initial)
    assert math.isfinite(S_f)
    assert 0.0 <= S_f <= 1.0
    if D_wall <= D_final:
        assert S_f == 1.0
    elif D_wall <= D_initial:
        assert S_f >= S_f_final * (1.0 - 1e-9)
    else:
        assert S_f <= S_f_final * (1.0 + 1e-9)


# --- TransitionSelector ------------------------------------------------------


def _MakeSimulator(D_wall=0.1, F_normal=0.0):
    dut = TransitionSelector(S_F_FINAL, D_FINAL, D_INITIAL, CONTACT_FORCE_N, RATE_HZ)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    dut.GetInputPort("D_wall").FixValue(context, [D_wall])
    dut.GetInputPort("F_normal").FixValue(context, [F_normal])
    simulator.Initialize()
    return dut, simulator, context


def _Outputs(dut, context):
    return tuple(
        float(dut.GetOutputPort(name).Eval(context)[0])
        for name in ("S_f", "S_v", "t_impact")
    )


def _NextTick(t):
    """The first tick time >= t [s] (ticks at k * PERIOD_S)."""
    return math.ceil(t / PERIOD_S - 1e-9) * PERIOD_S


def test_selector_ports():
    dut = TransitionSelector(S_F_FINAL, D_FINAL, D_INITIAL, CONTACT_FORCE_N, RATE_HZ)
    assert [dut.get_input_port(i).get_name() for i in range(2)] == [
        "D_wall",
        "F_normal",
    ]
    assert [dut.get_output_port(i).get_name() for i in range(4)] == [
        "S_f",
        "S_v",
        "t_impact",
        "t_contact",
    ]


def test_selector_follows_distance():
    dut, simulator, context = _MakeSimulator(D_wall=0.1)
    S_f, S_v, t_impact = _Outputs(dut, context)
    assert S_f == pytest.approx(_Sf(0.1))
    assert t_impact == math.inf
    t = 0.0
    for D in [0.08, 0.05, 0.03, 0.01, 0.002, 0.02]:
        t += 0.0051  # Change the input between ticks.
        dut.GetInputPort("D_wall").FixValue(context, [D])
        simulator.AdvanceTo(t)
        S_f, S_v, t_impact = _Outputs(dut, context)
        assert S_f == pytest.approx(_Sf(D), rel=1e-12)
        assert S_v == pytest.approx(1.0 - _Sf(D), rel=1e-12)
        assert t_impact == math.inf
        # Not latched in what it remembers: [S_f, latched, t_impact, felt, t_contact].
        last = dut.GetSubsystemByName("last")
        assert last.GetMyContextFromRoot(context).get_discrete_state(0).GetAtIndex(1) == 0.0


def test_selector_latches_on_distance():
    dut, simulator, context = _MakeSimulator(D_wall=0.03)
    simulator.AdvanceTo(0.011)
    assert _Outputs(dut, context)[2] == math.inf
    dut.GetInputPort("D_wall").FixValue(context, [D_FINAL])
    simulator.AdvanceTo(0.0135)
    S_f, S_v, t_impact = _Outputs(dut, context)
    assert S_f == 1.0 and S_v == 0.0
    assert t_impact == pytest.approx(_NextTick(0.011), abs=1e-12)
    assert t_impact == pytest.approx(0.012, abs=1e-12)
    # The disc is on the wall: S_f holds 1 even if the distance grows again.
    dut.GetInputPort("D_wall").FixValue(context, [0.04])
    simulator.AdvanceTo(0.1)
    assert _Outputs(dut, context) == (1.0, 0.0, pytest.approx(0.012, abs=1e-12))


def test_selector_latches_on_force():
    D = 0.02  # S_f < 1: the distance alone would not latch.
    dut, simulator, context = _MakeSimulator(D_wall=D)
    # Just below the threshold: no latch.
    dut.GetInputPort("F_normal").FixValue(context, [CONTACT_FORCE_N - 0.1])
    simulator.AdvanceTo(0.0051)
    S_f, _, t_impact = _Outputs(dut, context)
    assert S_f == pytest.approx(_Sf(D)) and S_f < 1.0
    assert t_impact == math.inf
    dut.GetInputPort("F_normal").FixValue(context, [CONTACT_FORCE_N + 1.0])
    simulator.AdvanceTo(0.0081)
    S_f, S_v, t_impact = _Outputs(dut, context)
    assert (S_f, S_v) == (1.0, 0.0)
    assert t_impact == pytest.approx(_NextTick(0.0051), abs=1e-12)
    # Contact was felt at the same tick.
    t_contact = float(dut.GetOutputPort("t_contact").Eval(context)[0])
    assert t_contact == pytest.approx(0.006, abs=1e-12)
    # Leaving contact does not unlatch.
    dut.GetInputPort("F_normal").FixValue(context, [0.0])
    simulator.AdvanceTo(0.05)
    assert _Outputs(dut, context)[0] == 1.0
    assert _Outputs(dut, context)[2] == pytest.approx(0.006, abs=1e-12)
    assert float(dut.GetOutputPort("t_contact").Eval(context)[0]) == t_contact


def test_selector_without_contact_latch_waits_for_the_distance():
    # contact_latch=False is Eq. 13 as printed: t_impact when S_f reaches 1;
    # the felt contact still sets t_contact.
    D = 0.02
    dut = TransitionSelector(S_F_FINAL, D_FINAL, D_INITIAL, CONTACT_FORCE_N, RATE_HZ,
                             contact_latch=False)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    dut.GetInputPort("D_wall").FixValue(context, [D])
    dut.GetInputPort("F_normal").FixValue(context, [CONTACT_FORCE_N + 5.0])
    simulator.Initialize()
    simulator.AdvanceTo(0.0101)
    S_f, _, t_impact = _Outputs(dut, context)
    assert S_f == pytest.approx(_Sf(D)) and t_impact == math.inf
    assert float(dut.GetOutputPort("t_contact").Eval(context)[0]) == 0.0
    dut.GetInputPort("D_wall").FixValue(context, [D_FINAL])
    simulator.AdvanceTo(0.0121)
    assert _Outputs(dut, context)[0] == 1.0
    assert _Outputs(dut, context)[2] == pytest.approx(0.012, abs=1e-12)


def test_selector_contact_after_distance_latch():
    # The distance latches first; t_contact waits for the force.
    dut, simulator, context = _MakeSimulator(D_wall=D_FINAL)
    assert _Outputs(dut, context)[2] == 0.0
    assert float(dut.GetOutputPort("t_contact").Eval(context)[0]) == math.inf
    simulator.AdvanceTo(0.0301)
    assert float(dut.GetOutputPort("t_contact").Eval(context)[0]) == math.inf
    dut.GetInputPort("F_normal").FixValue(context, [CONTACT_FORCE_N])
    simulator.AdvanceTo(0.0341)
    assert float(dut.GetOutputPort("t_contact").Eval(context)[0]) == pytest.approx(
        _NextTick(0.0301), abs=1e-12)
    assert _Outputs(dut, context)[2] == 0.0  # t_impact unchanged.


def test_selector_latches_at_initialization():
    dut, simulator, context = _MakeSimulator(D_wall=0.0)
    assert _Outputs(dut, context) == (1.0, 0.0, 0.0)


def test_selector_nan_distance_holds():
    dut, simulator, context = _MakeSimulator(D_wall=0.03)
    simulator.AdvanceTo(0.0101)
    held = _Outputs(dut, context)
    dut.GetInputPort("D_wall").FixValue(context, [math.nan])
    simulator.AdvanceTo(0.0301)
    assert _Outputs(dut, context) == held
    assert held[0] == pytest.approx(_Sf(0.03))
    # A NaN force does not latch either.
    dut.GetInputPort("F_normal").FixValue(context, [math.nan])
    simulator.AdvanceTo(0.0401)
    assert _Outputs(dut, context) == held
    dut.GetInputPort("D_wall").FixValue(context, [0.01])
    simulator.AdvanceTo(0.0501)
    assert _Outputs(dut, context)[0] == pytest.approx(_Sf(0.01))


def test_selector_answers_its_tick_at_the_tick_time():
    # Without a Simulator: the outputs at a chosen time are that tick's.
    dut = TransitionSelector(S_F_FINAL, D_FINAL, D_INITIAL, CONTACT_FORCE_N, RATE_HZ)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("D_wall").FixValue(context, [0.03])
    dut.GetInputPort("F_normal").FixValue(context, [0.0])
    assert _Outputs(dut, context) == (pytest.approx(_Sf(0.03)), pytest.approx(1 - _Sf(0.03)),
                                      math.inf)  # nothing remembered: not latched
    dut.GetInputPort("D_wall").FixValue(context, [0.0001])
    context.SetTime(1.2341)  # between ticks: the last tick's time, 1.234
    assert _Outputs(dut, context) == (1.0, 0.0, pytest.approx(1.234, abs=1e-12))
    assert math.isinf(dut.GetOutputPort("t_contact").Eval(context)[0])
    dut.GetInputPort("F_normal").FixValue(context, [CONTACT_FORCE_N])
    assert dut.GetOutputPort("t_contact").Eval(context)[0] == pytest.approx(1.234, abs=1e-12)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(S_f_final=1.5), "S_f_final"),
        (dict(D_final=-1.0), "D_final"),
        (dict(D_initial=0.0001), "D_initial"),
        (dict(contact_force_N=0.0), "contact_force_N"),
        (dict(rate_hz=0.0), "rate_hz"),
    ],
)
def test_selector_invalid_arguments(kwargs, name):
    args = dict(
        S_f_final=S_F_FINAL,
        D_final=D_FINAL,
        D_initial=D_INITIAL,
        contact_force_N=CONTACT_FORCE_N,
        rate_hz=RATE_HZ,
    )
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        TransitionSelector(**args)


# --- The approach schedule (ours): ApproachSpeed, ApproachSpeedLimit ---------

V_C, A_B, D_C = 0.002, 0.5, 0.001  # creep speed [m/s], deceleration [m/s^2], creep from [m]


def test_approach_speed_decelerates_evenly_to_the_creep_speed():
    from grinding.control.transition import ApproachSpeed

    # Inside the creep distance (and without a distance), the creep speed.
    for D in (0.0, 0.0005, D_C, -0.001, math.nan, math.inf * 0):
        assert ApproachSpeed(D, V_C, A_B, D_C) == V_C
    # Beyond it, the speed from which the deceleration A_B reaches V_C at D_C:
    # v^2 - V_C^2 = 2 A_B (D - D_C), i.e. d(v^2/2)/dD = A_B (an even deceleration).
    D = np.linspace(D_C + 1e-4, 0.05, 200)
    v = np.array([ApproachSpeed(x, V_C, A_B, D_C) for x in D])
    np.testing.assert_allclose(np.gradient(v * v / 2, D), A_B, rtol=1e-6)
    assert ApproachSpeed(D_C + 0.01, V_C, A_B, D_C) == pytest.approx(
        math.sqrt(V_C ** 2 + 2 * A_B * 0.01))
    # Followed in time from 100 mm/s, the disc covers the last 10 mm in about
    # (v0 - V_C) / A_B plus the creep: integrate dD/dt = -min(v0, v(D)).
    D, t, dt, v0 = 0.02, 0.0, 1e-5, 0.1
    while D > 0.0:
        D -= min(v0, ApproachSpeed(D, V_C, A_B, D_C)) * dt
        t += dt
    decel = (v0 - V_C) / A_B
    expected = ((0.02 - D_C - (v0 ** 2 - V_C ** 2) / (2 * A_B)) / v0 + decel + D_C / V_C)
    assert t == pytest.approx(expected, rel=0.01)


def test_approach_speed_limit_lifts_at_the_felt_contact():
    from grinding.control.transition import ApproachSpeed, ApproachSpeedLimit

    dut = ApproachSpeedLimit(V_C, A_B, D_C)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("D_wall").FixValue(context, [0.004])
    dut.GetInputPort("t_contact").FixValue(context, [math.inf])
    assert dut.GetOutputPort("speed_limit").Eval(context)[0] == pytest.approx(
        ApproachSpeed(0.004, V_C, A_B, D_C))
    dut.GetInputPort("t_contact").FixValue(context, [1.2])  # felt: the path runs as planned
    assert dut.GetOutputPort("speed_limit").Eval(context)[0] == math.inf
    with pytest.raises(ValueError, match="creep_speed"):
        ApproachSpeedLimit(0.0, A_B, D_C)
    with pytest.raises(ValueError, match="creep_distance"):
        ApproachSpeedLimit(V_C, A_B, -1.0)
