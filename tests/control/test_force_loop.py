"""Tests of the force loop (Eq. 7, 13) and the moving-average filter."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator

from grinding.control.force_loop import (
    FilteredReference,
    ForceCommand,
    ForceLoop,
    ForceReference,
    MovingAverageFilter,
    MovingAverageStep,
    ReferenceIntegral,
    TouchTime,
)

# Paper's values: 80 N final force, 500 Hz loop, 1000 Hz sensor, n = 200.
F_FINAL_N, W_S, F_0_N = 80.0, 1.0, 10.0
K_PF, D_F = 1.2, 3000.0  # [-], [N.s/m]
LOOP_HZ, SENSOR_HZ, N_SAMPLES = 500.0, 1000.0, 200


# --- ForceReference (Eq. 13) -------------------------------------------------


@pytest.mark.parametrize(
    "t, expected",
    [
        (0.0, 0.0),
        (2.0, 0.0),  # t <= t_impact.
        (2.25, 10.0 + 70.0 * 0.25),
        (2.5, 45.0),
        (3.0, 80.0),  # t = t_impact + w: end of the ramp.
        (3.5, 80.0),
        (100.0, 80.0),
    ],
)
def test_reference_piecewise(t, expected):
    assert ForceReference(t, 2.0, F_FINAL_N, W_S, F_0_N) == pytest.approx(expected)


def test_reference_zero_before_impact():
    for t in [0.0, 1.0, 1e6]:
        assert ForceReference(t, math.inf, F_FINAL_N, W_S, F_0_N) == 0.0


def test_reference_ramp_slope():
    t_impact = 0.7
    t1, t2 = t_impact + 0.2 * W_S, t_impact + 0.9 * W_S
    F1 = ForceReference(t1, t_impact, F_FINAL_N, W_S, F_0_N)
    F2 = ForceReference(t2, t_impact, F_FINAL_N, W_S, F_0_N)
    assert (F2 - F1) / (t2 - t1) == pytest.approx((F_FINAL_N - F_0_N) / W_S)
    # Just after the impact the ramp starts at F_0 (Eq. 13).
    assert ForceReference(t_impact + 1e-12, t_impact, F_FINAL_N, W_S, F_0_N) == (
        pytest.approx(F_0_N)
    )


def test_reference_continuous_at_ramp_end():
    t_impact = 0.7
    t_end = t_impact + W_S
    for h in [1e-6, 1e-9]:
        left = ForceReference(t_end - h, t_impact, F_FINAL_N, W_S, F_0_N)
        right = ForceReference(t_end + h, t_impact, F_FINAL_N, W_S, F_0_N)
        assert left == pytest.approx(F_FINAL_N, abs=100 * h)
        assert right == F_FINAL_N


def test_reference_equals_paper_when_F0_is_zero():
    t_impact, r_f = 0.5, F_FINAL_N / W_S  # The paper's r_f.
    for t in np.linspace(t_impact, t_impact + W_S, 11)[1:]:
        paper = r_f * (t - t_impact) + 0.0
        assert ForceReference(t, t_impact, F_FINAL_N, W_S, 0.0) == pytest.approx(paper)


def test_reference_invalid():
    with pytest.raises(ValueError, match="^w must"):
        ForceReference(1.0, 0.0, F_FINAL_N, -1.0, F_0_N)
    with pytest.raises(ValueError, match="t_impact"):
        ForceReference(1.0, math.nan, F_FINAL_N, W_S, F_0_N)


# --- ForceCommand (Eq. 7) ----------------------------------------------------


def test_command_by_hand():
    # F_cmd = F_d + K_PF (F_d - F_res): 80 + 1.2 * (80 - 70) = 92 N.
    assert ForceCommand(80.0, 70.0, 1.2) == pytest.approx(92.0)
    # Pressing harder than desired lowers the command: 80 + 1.2 * (80 - 90) = 68.
    assert ForceCommand(80.0, 90.0, 1.2) == pytest.approx(68.0)
    # Before impact: F_d = 0 gives -K_PF F_res.
    assert ForceCommand(0.0, 5.0, 1.2) == pytest.approx(-6.0)


def test_command_damping_sign():
    undamped = ForceCommand(80.0, 70.0, 1.2)
    # Moving toward the wall (v_n > 0) lowers the command by D_f v_n.
    toward = ForceCommand(80.0, 70.0, 1.2, D_f=3000.0, v_n=0.01)
    away = ForceCommand(80.0, 70.0, 1.2, D_f=3000.0, v_n=-0.01)
    assert toward == pytest.approx(undamped - 30.0)
    assert away == pytest.approx(undamped + 30.0)
    # D_f = 0: the paper's law, whatever v_n.
    assert ForceCommand(80.0, 70.0, 1.2, D_f=0.0, v_n=0.3) == undamped


def test_command_invalid():
    with pytest.raises(ValueError, match="K_PF"):
        ForceCommand(80.0, 70.0, -1.0)
    with pytest.raises(ValueError, match="D_f"):
        ForceCommand(80.0, 70.0, 1.2, D_f=-1.0)


def test_command_compares_with_given_reference():
    # F_cmd = F_d + K_PF (F_ref - F_res) - D_f v_n, by hand.
    assert ForceCommand(50.0, 40.0, 1.2, 3000.0, 0.001, F_ref=45.0) == pytest.approx(
        50.0 + 1.2 * 5.0 - 3.0)
    assert ForceCommand(50.0, 40.0, 1.2, F_ref=None) == ForceCommand(50.0, 40.0, 1.2)


# --- ReferenceIntegral and FilteredReference -----------------------------------


@pytest.mark.parametrize("t", [0.5, 2.0, 2.3, 2.999, 3.0, 3.4, 10.0])
def test_reference_integral_against_quadrature(t):
    t_impact = 2.0
    s = np.linspace(0.0, t, 200001)
    F = np.array([ForceReference(x, t_impact, F_FINAL_N, W_S, F_0_N) for x in s])
    expected = float(np.sum((F[1:] + F[:-1]) / 2 * np.diff(s)))
    assert ReferenceIntegral(t, t_impact, F_FINAL_N, W_S, F_0_N) == pytest.approx(
        expected, abs=2e-3)
    assert ReferenceIntegral(t, math.inf, F_FINAL_N, W_S, F_0_N) == 0.0


@pytest.mark.parametrize("t_contact", [2.0, 2.07, 2.5])
def test_filtered_reference_equals_moving_average_of_samples(t_contact):
    # The reference through the sensor's moving average (n samples at 1 kHz),
    # with the samples before the first felt contact counted as zero.
    t_impact, window = 2.0, N_SAMPLES / SENSOR_HZ
    dut = MovingAverageFilter(N_SAMPLES, SENSOR_HZ)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    port = dut.GetInputPort("F_measured")
    port.FixValue(context, [0.0])
    simulator.Initialize()
    k = 0
    for t_check in [2.05, 2.2, 2.6, 3.05, 3.3, 4.0]:
        while k / SENSOR_HZ <= t_check + 1e-12:
            t_k = k / SENSOR_HZ
            F = ForceReference(t_k, t_impact, F_FINAL_N, W_S, F_0_N) if t_k > t_contact else 0.0
            _Feed(simulator, port, context, k, [F])  # its own sample is in the tick's mean
            k += 1
        t_last = (k - 1) / SENSOR_HZ
        expected = float(dut.GetOutputPort("F_filtered").Eval(context)[0])
        got = FilteredReference(t_last, t_impact, t_contact, F_FINAL_N, W_S, F_0_N, window)
        # Continuous integral against the sum of samples: half a sample of
        # the 70 N/s ramp, plus one sample of the F_0 step.
        assert got == pytest.approx(expected, abs=F_0_N / N_SAMPLES + 0.1)


def test_filtered_reference_zero_before_contact_and_settles():
    args = (F_FINAL_N, W_S, F_0_N, 0.2)
    assert FilteredReference(2.5, 2.0, math.inf, *args) == 0.0
    assert FilteredReference(2.5, 2.0, 2.5, *args) == 0.0
    assert FilteredReference(5.0, 2.0, 2.1, *args) == pytest.approx(F_FINAL_N)
    # On the ramp, a full window lags the reference by half the window.
    F_mid = ForceReference(2.5 - 0.1, 2.0, *args[:3])
    assert FilteredReference(2.5, 2.0, 2.0, *args) == pytest.approx(F_mid)
    with pytest.raises(ValueError, match="window_s"):
        FilteredReference(2.5, 2.0, 2.0, F_FINAL_N, W_S, F_0_N, 0.0)


# --- MovingAverageStep -------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(
    n=st.integers(1, 12),
    samples=st.lists(
        st.one_of(st.floats(-1e3, 1e3), st.just(math.nan)), min_size=1, max_size=40
    ),
)
def test_step_equals_mean_of_last_n_finite_samples(n, samples):
    buffer, index = np.zeros(n), 0
    kept = [0.0] * n  # The filter starts at rest: n zeros.
    for s in samples:
        buffer, index, mean = MovingAverageStep(buffer, index, s)
        if not math.isnan(s):
            kept.append(s)
        assert mean == pytest.approx(sum(kept[-n:]) / n, rel=1e-9, abs=1e-9)


# --- MovingAverageFilter -----------------------------------------------------


def _MakeFilter(n=N_SAMPLES, value=0.0):
    dut = MovingAverageFilter(n, SENSOR_HZ)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    dut.GetInputPort("F_measured").FixValue(context, [value])
    simulator.Initialize()
    return dut, simulator, context


def _Feed(simulator, port, context, k, value):
    """Gives the sample with index k (at k / rate) and advances to its tick.

    The input changes after the previous tick's update, and the filter is read at the
    sample's tick before its own update: its output then has sample k in its mean
    (the simulator is initialized, at t = 0, before sample 0).
    """
    if k > 0:
        simulator.AdvanceTo((k - 0.5) / SENSOR_HZ)
    port.FixValue(context, value)
    if k > 0:
        simulator.AdvanceTo(k / SENSOR_HZ)


def _AtSample(simulator, k):
    """Advances to the tick of the sample with index k, the input unchanged."""
    simulator.AdvanceTo(k / SENSOR_HZ)


def _Filtered(dut, context):
    return float(dut.GetOutputPort("F_filtered").Eval(context)[0])


def test_filter_step_response():
    A = 80.0
    dut, simulator, context = _MakeFilter(value=0.0)
    _AtSample(simulator, N_SAMPLES - 1)  # A full buffer of zeros.
    assert _Filtered(dut, context) == 0.0
    _Feed(simulator, dut.GetInputPort("F_measured"), context, N_SAMPLES, [A])
    assert _Filtered(dut, context) == pytest.approx(A / N_SAMPLES, rel=1e-12)
    for j in [1, 50, 100, N_SAMPLES - 1]:
        _AtSample(simulator, N_SAMPLES + j)
        assert _Filtered(dut, context) == pytest.approx(A * (j + 1) / N_SAMPLES, rel=1e-12)
    _AtSample(simulator, 2 * N_SAMPLES - 1)
    assert _Filtered(dut, context) == pytest.approx(A, rel=1e-12)  # after n samples
    _AtSample(simulator, 3 * N_SAMPLES)
    assert _Filtered(dut, context) == pytest.approx(A, rel=1e-12)


def test_filter_answers_its_tick_and_starts_at_rest():
    A = 80.0
    dut, simulator, context = _MakeFilter(value=A)
    # The tick's sample is in the tick's mean (no period added); the rest of the
    # buffer starts at zero.
    assert _Filtered(dut, context) == pytest.approx(A / N_SAMPLES)
    for k in [1, 2, 10, N_SAMPLES // 2]:
        _AtSample(simulator, k)
        assert _Filtered(dut, context) == pytest.approx(A * (k + 1) / N_SAMPLES, rel=1e-12)
    # A single noisy first sample moves the mean by sample / n only.
    dut, simulator, context = _MakeFilter(n=10, value=5.0)
    assert _Filtered(dut, context) == pytest.approx(0.5)
    # One sample: the filter is the sample itself.
    dut, simulator, context = _MakeFilter(n=1, value=5.0)
    dut.GetInputPort("F_measured").FixValue(context, [7.0])
    assert _Filtered(dut, context) == 7.0


def test_filter_ramp_lags_by_half_window():
    # For x_k = k the mean of the last n samples is k - (n - 1) / 2.
    n = 20
    dut, simulator, context = _MakeFilter(n=n)
    for k in range(3 * n):
        _Feed(simulator, dut.GetInputPort("F_measured"), context, k, [float(k)])
        if k >= n - 1:
            assert _Filtered(dut, context) == pytest.approx(k - (n - 1) / 2.0)


def test_filter_is_drakes_cpp_blocks():
    # No Python block: the FIR is a delay line and a running sum in C++.
    dut = MovingAverageFilter(N_SAMPLES, SENSOR_HZ, size=3)
    names = {type(system).__name__ for system in dut.GetSystems()}
    assert names <= {"DiscreteTimeDelay", "LinearSystem", "Selector", "PassThrough"}, names
    assert {type(system).__name__ for system in MovingAverageFilter(2, SENSOR_HZ).GetSystems()
            } <= {"ZeroOrderHold", "LinearSystem", "Selector", "PassThrough"}


def test_filter_invalid():
    with pytest.raises(ValueError, match="^n must"):
        MovingAverageFilter(0, SENSOR_HZ)
    with pytest.raises(ValueError, match="rate_hz"):
        MovingAverageFilter(10, -1.0)
    with pytest.raises(ValueError, match="size"):
        MovingAverageFilter(10, SENSOR_HZ, size=0)


@pytest.mark.parametrize("n", [2, 3, 7])
def test_vector_filter_is_the_mean_step_per_element(n):
    rng = np.random.default_rng(3)
    k = 3
    dut = MovingAverageFilter(n, SENSOR_HZ, size=k)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    samples = 80.0 * rng.normal(size=(2500, k))
    buffer, index = np.zeros((n, k)), 0
    simulator.Initialize()
    for i, x in enumerate(samples):
        _Feed(simulator, dut.GetInputPort("F_measured"), context, i, x)
        buffer, index, mean = MovingAverageStep(buffer, index, x)
        # The running sum against the exact mean: rounding only.
        np.testing.assert_allclose(dut.GetOutputPort("F_filtered").Eval(context), mean,
                                   atol=1e-11)


# --- ForceLoop ---------------------------------------------------------------


def _Tick(dut, context) -> np.ndarray:
    """[F_d, F_cmd] at the context's time (a tick): the tick's own answer."""
    return np.array([dut.GetOutputPort("F_d").Eval(context)[0],
                     dut.GetOutputPort("F_cmd").Eval(context)[0]])


def _SetLast(dut, context, x, dated=0.0, t_touch=0.0) -> None:
    """Sets what the loop remembers of its previous tick (its memory): [F_d, F_cmd] and the
    dated touch."""
    last = dut.GetSubsystemByName("last")
    last.GetMyMutableContextFromRoot(context).SetDiscreteState(
        np.concatenate([np.asarray(x, float), [dated, t_touch]]))


def _MakeLoop(feedback="eq7"):
    dut = ForceLoop(F_FINAL_N, W_S, F_0_N, K_PF, D_F, LOOP_HZ, WINDOW_S, feedback)
    context = dut.CreateDefaultContext()
    return dut, context


WINDOW_S = N_SAMPLES / SENSOR_HZ


def _Fix(dut, context, t_impact, F_filtered, v_normal, t_contact=math.inf):
    dut.GetInputPort("t_impact").FixValue(context, [t_impact])
    dut.GetInputPort("t_contact").FixValue(context, [t_contact])
    dut.GetInputPort("F_filtered").FixValue(context, [F_filtered])
    dut.GetInputPort("v_normal").FixValue(context, [v_normal])


def test_loop_ports():
    dut, _ = _MakeLoop()
    assert [dut.get_input_port(i).get_name() for i in range(4)] == [
        "t_impact",
        "t_contact",
        "F_filtered",
        "v_normal",
    ]
    assert [dut.get_output_port(i).get_name() for i in range(2)] == ["F_d", "F_cmd"]


@pytest.mark.parametrize(
    "t_tick, t_impact, F_res, v_n",
    [
        (0.0, math.inf, 0.0, 0.01),
        (0.4, math.inf, 3.0, 0.005),  # Before impact: F_cmd = -K_PF F_res - D_f v_n.
        (1.0, 1.0, 4.0, 0.002),  # At t_impact: F_d = 0.
        (1.25, 1.0, 20.0, 0.0),  # On the ramp.
        (1.9, 1.0, 60.0, -0.001),
        (2.5, 1.0, 78.0, 0.0001),  # After the ramp.
    ],
)
def test_loop_eq7_matches_pure_functions(t_tick, t_impact, F_res, v_n):
    dut, context = _MakeLoop("eq7")
    _Fix(dut, context, t_impact, F_res, v_n)
    context.SetTime(t_tick)
    x = _Tick(dut, context)
    F_d = ForceReference(t_tick, t_impact, F_FINAL_N, W_S, F_0_N)
    F_cmd = ForceCommand(F_d, F_res, K_PF, D_F, v_n)
    np.testing.assert_allclose(x, [F_d, F_cmd], rtol=1e-12, atol=1e-12)
    # By hand, independently of the pure functions.
    if t_tick <= t_impact:
        assert F_cmd == pytest.approx(-K_PF * F_res - D_F * v_n)


@pytest.mark.parametrize(
    "t_tick, t_impact, t_contact, F_res, v_n",
    [
        (0.4, math.inf, math.inf, 3.0, 0.005),  # Free space: damping only.
        (1.1, 1.0, math.inf, 0.5, 0.004),  # Ramp started, not touching yet.
        (1.2, 1.0, 1.15, 9.0, 0.001),  # Touching: matched feedback.
        (1.6, 1.0, 1.15, 45.0, 0.0),
        (3.0, 1.0, 1.15, 79.0, 0.0),
        (1.3, math.inf, 1.2, 4.0, 0.0),  # Felt before the distance said so.
    ],
)
def test_loop_matched_gates_feedback_until_contact(t_tick, t_impact, t_contact, F_res, v_n):
    dut, context = _MakeLoop("matched")
    _Fix(dut, context, t_impact, F_res, v_n, t_contact)
    context.SetTime(t_tick)
    F_d_out, F_cmd = _Tick(dut, context)
    F_d = ForceReference(t_tick, t_impact, F_FINAL_N, W_S, F_0_N)
    assert F_d_out == pytest.approx(F_d, abs=1e-12)
    if t_tick <= t_contact:
        assert F_cmd == pytest.approx(F_d - D_F * v_n, abs=1e-9)
    else:
        F_ref = FilteredReference(t_tick, t_impact, t_contact, F_FINAL_N, W_S, F_0_N,
                                  WINDOW_S)
        assert F_cmd == pytest.approx(F_d + K_PF * (F_ref - F_res) - D_F * v_n, abs=1e-9)
        # A steady force equal to the settled reference gives no feedback.
    if t_tick == 3.0:
        assert F_cmd == pytest.approx(F_FINAL_N + K_PF * (F_FINAL_N - F_res))


@pytest.mark.parametrize("feedback", ["matched", "eq7"])
def test_loop_damping_from_contact_leaves_the_approach_undamped(feedback):
    # approach_damping=False: D_f acts from the first felt contact on, as a
    # hard switch applies it; before it the command has no -D_f v_n term.
    v_n = 0.015  # approaching at the paper's speed
    for approach_damping, t_contact, damped in ((True, math.inf, True),
                                                (False, math.inf, False),
                                                (False, 0.3, True)):
        dut = ForceLoop(F_FINAL_N, W_S, F_0_N, K_PF, D_F, LOOP_HZ, WINDOW_S, feedback,
                        approach_damping=approach_damping)
        context = dut.CreateDefaultContext()
        _Fix(dut, context, math.inf, 0.0, v_n, t_contact)
        context.SetTime(0.4)
        F_cmd = _Tick(dut, context)[1]
        assert F_cmd == pytest.approx(-D_F * v_n if damped else 0.0, abs=1e-9), (
            approach_damping, t_contact)


def test_loop_matched_ramp_without_spurious_error():
    # If the filtered force is exactly the filtered reference (a contact
    # force that follows F_d), the matched loop commands F_d itself, while
    # Eq. 7 as printed adds K_PF x (rate x half the window).
    t_impact, t_contact, t = 1.0, 1.0, 1.5
    F_res = FilteredReference(t, t_impact, t_contact, F_FINAL_N, W_S, F_0_N, WINDOW_S)
    F_d = ForceReference(t, t_impact, F_FINAL_N, W_S, F_0_N)
    for feedback, extra in (("matched", 0.0),
                            ("eq7", K_PF * (F_FINAL_N - F_0_N) / W_S * WINDOW_S / 2)):
        dut, context = _MakeLoop(feedback)
        _Fix(dut, context, t_impact, F_res, 0.0, t_contact)
        context.SetTime(t)
        F_cmd = _Tick(dut, context)[1]
        assert F_cmd == pytest.approx(F_d + extra, abs=1e-6)


def test_loop_in_simulator_holds_last_tick():
    dut, _ = _MakeLoop()
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    t_impact, F_res, v_n = 0.1, 30.0, 0.004
    _Fix(dut, context, math.inf, F_res, v_n)
    simulator.Initialize()
    assert dut.GetOutputPort("F_cmd").Eval(context)[0] == pytest.approx(
        -K_PF * F_res - D_F * v_n
    )
    _Fix(dut, context, t_impact, F_res, v_n)
    for t in [0.0501, 0.3333, 0.7777, 1.2001]:
        simulator.AdvanceTo(t)
        t_tick = math.floor(t * LOOP_HZ) / LOOP_HZ  # The last tick at or before t.
        F_d = ForceReference(t_tick, t_impact, F_FINAL_N, W_S, F_0_N)
        assert dut.GetOutputPort("F_d").Eval(context)[0] == pytest.approx(F_d)
        assert dut.GetOutputPort("F_cmd").Eval(context)[0] == pytest.approx(
            ForceCommand(F_d, F_res, K_PF, D_F, v_n)
        )


def test_loop_holds_on_nan_input():
    for feedback in ForceLoop.FEEDBACKS:
        dut, context = _MakeLoop(feedback)
        _Fix(dut, context, 0.0, 50.0, 0.0, 0.1)
        context.SetTime(0.5)
        x = _Tick(dut, context)
        _SetLast(dut, context, x)  # as its memory samples it at the tick
        _Fix(dut, context, 0.0, math.nan, 0.0, 0.1)
        context.SetTime(0.6)
        held = _Tick(dut, context)
        np.testing.assert_array_equal(held, x)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(w=-1.0), "^w must"),
        (dict(K_PF=-0.1), "K_PF"),
        (dict(D_f=-1.0), "D_f"),
        (dict(F_final=math.nan), "F_final"),
        (dict(rate_hz=0.0), "rate_hz"),
        (dict(window_s=-0.2), "window_s"),
        (dict(feedback="pid"), "feedback"),
        (dict(ramp_start="impact"), "ramp_start"),
    ],
)
def test_loop_invalid(kwargs, name):
    args = dict(
        F_final=F_FINAL_N, w=W_S, F_0=F_0_N, K_PF=K_PF, D_f=D_F, rate_hz=LOOP_HZ
    )
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        ForceLoop(**args)


# --- The ramp from the felt contact (gains.force_ramp_start: contact) --------


def test_reference_holds_F_0_from_the_impact_until_the_ramp_starts():
    t_impact, t_ramp = 1.0, 1.4
    assert ForceReference(0.9, t_impact, F_FINAL_N, W_S, F_0_N, t_ramp) == 0.0
    for t in (1.0 + 1e-9, 1.2, 1.4):  # held over (t_impact, t_ramp]
        assert ForceReference(t, t_impact, F_FINAL_N, W_S, F_0_N, t_ramp) == F_0_N
    # Then Eq. 13's ramp, shifted to t_ramp, and F_final after it.
    assert ForceReference(1.9, t_impact, F_FINAL_N, W_S, F_0_N, t_ramp) == pytest.approx(
        F_0_N + (F_FINAL_N - F_0_N) * 0.5)
    assert ForceReference(2.5, t_impact, F_FINAL_N, W_S, F_0_N, t_ramp) == F_FINAL_N
    # Not felt yet (+inf): F_0 for good; a ramp start before t_impact is t_impact's.
    assert ForceReference(99.0, t_impact, F_FINAL_N, W_S, F_0_N, math.inf) == F_0_N
    assert ForceReference(1.5, t_impact, F_FINAL_N, W_S, F_0_N, 0.2) == ForceReference(
        1.5, t_impact, F_FINAL_N, W_S, F_0_N)
    with pytest.raises(ValueError, match="t_ramp"):
        ForceReference(1.5, t_impact, F_FINAL_N, W_S, F_0_N, math.nan)


@pytest.mark.parametrize("t", [0.5, 1.2, 1.4, 1.7, 2.4, 2.41, 5.0])
def test_reference_integral_with_a_held_F_0_against_quadrature(t):
    t_impact, t_ramp = 1.0, 1.4
    s = np.linspace(0.0, t, 200001)
    F = np.array([ForceReference(x, t_impact, F_FINAL_N, W_S, F_0_N, t_ramp) for x in s])
    expected = float(np.sum((F[1:] + F[:-1]) / 2 * np.diff(s)))
    assert ReferenceIntegral(t, t_impact, F_FINAL_N, W_S, F_0_N, t_ramp) == pytest.approx(
        expected, abs=3e-3)


@pytest.mark.parametrize("t_touch", [1.03, 1.1, 1.18])
def test_touch_time_dates_a_step_of_F_0_from_the_filtered_force(t_touch):
    # Independently: the paper's moving average of a force that steps to F_0 at
    # t_touch, read at the felt contact, dates the step back to t_touch.
    dut = MovingAverageFilter(N_SAMPLES, SENSOR_HZ)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    port = dut.GetInputPort("F_measured")
    port.FixValue(context, [0.0])
    simulator.Initialize()
    t_felt = 1.2
    for k in range(int(round(t_felt * SENSOR_HZ)) + 1):
        _Feed(simulator, port, context, k, [F_0_N if k / SENSOR_HZ >= t_touch else 0.0])
    F_filtered = float(dut.GetOutputPort("F_filtered").Eval(context)[0])
    assert TouchTime(t_felt, F_filtered, F_0_N, WINDOW_S, 1.0) == pytest.approx(
        t_touch, abs=1.5 / SENSOR_HZ)
    # Clamped: never before the impact (F_0 held only from there) nor a window
    # back, never after the tick; no held force: the tick itself.
    assert TouchTime(t_felt, F_filtered, F_0_N, WINDOW_S, 1.15) >= 1.15
    assert TouchTime(t_felt, 10 * F_0_N, F_0_N, WINDOW_S, 0.0) == pytest.approx(
        t_felt - WINDOW_S)
    assert TouchTime(t_felt, -1.0, F_0_N, WINDOW_S, 0.0) == t_felt
    assert TouchTime(t_felt, F_filtered, 0.0, WINDOW_S, 0.0) == t_felt


def _MakeContactLoop(reference_input=False):
    dut = ForceLoop(F_FINAL_N, W_S, F_0_N, K_PF, D_F, LOOP_HZ, WINDOW_S, "matched",
                    ramp_start="contact", reference_input=reference_input)
    return dut, dut.CreateDefaultContext()


def test_loop_from_contact_holds_F_0_and_starts_the_feedback_without_a_jump():
    dut, context = _MakeContactLoop()
    t_impact, t_contact = 1.0, 1.3
    # Latched (S_f reached 1), not felt: F_d holds F_0, no feedback, damping only.
    _Fix(dut, context, t_impact, 0.3, 0.002)
    context.SetTime(1.2)
    assert _Tick(dut, context) == pytest.approx([F_0_N, F_0_N - D_F * 0.002])
    # The first tick after the felt contact dates the touch from the filtered
    # force (TouchTime) and counts the reference from it: the feedback starts at 0.
    F_res = 4.0
    _Fix(dut, context, t_impact, F_res, 0.0, t_contact)
    t = t_contact + 1.0 / LOOP_HZ
    context.SetTime(t)
    F_d, F_cmd = _Tick(dut, context)
    assert F_d == pytest.approx(ForceReference(t, t_impact, F_FINAL_N, W_S, F_0_N, t_contact))
    t_touch = TouchTime(t, F_res, F_0_N, WINDOW_S, t_impact)
    F_ref = FilteredReference(t, t_impact, t_touch, F_FINAL_N, W_S, F_0_N, WINDOW_S, t_contact)
    assert F_ref == pytest.approx(F_res, abs=0.05)
    assert F_cmd == pytest.approx(F_d + K_PF * (F_ref - F_res))
    # Without the dating (the latch's ramp gates at the felt contact) the same
    # tick's feedback is K_PF (a tick's worth of reference - F_res): a 4.7 N drop.
    latch = ForceLoop(F_FINAL_N, W_S, F_0_N, K_PF, D_F, LOOP_HZ, WINDOW_S, "matched")
    lctx = latch.CreateDefaultContext()
    _Fix(latch, lctx, t_contact, F_res, 0.0, t_contact)
    lctx.SetTime(t)
    drop = _Tick(latch, lctx)[1] - ForceReference(t, t_contact, F_FINAL_N, W_S, F_0_N)
    assert drop == pytest.approx(K_PF * (FilteredReference(
        t, t_contact, t_contact, F_FINAL_N, W_S, F_0_N, WINDOW_S) - F_res))
    assert drop < -4.0
    # The dated touch is remembered: a later tick uses it, not a new date.
    _SetLast(dut, context, [F_d, F_cmd], dated=1.0, t_touch=t_touch)
    t2 = t + 0.1
    context.SetTime(t2)
    _Fix(dut, context, t_impact, 30.0, 0.0, t_contact)
    F_ref2 = FilteredReference(t2, t_impact, t_touch, F_FINAL_N, W_S, F_0_N, WINDOW_S,
                               t_contact)
    F_d2 = ForceReference(t2, t_impact, F_FINAL_N, W_S, F_0_N, t_contact)
    assert _Tick(dut, context)[1] == pytest.approx(F_d2 + K_PF * (F_ref2 - 30.0))


def test_loop_damps_relative_to_the_path_speed_before_the_latch():
    dut, context = _MakeContactLoop(reference_input=True)
    v_n, v_ref = 0.006, 0.004
    _Fix(dut, context, math.inf, 0.0, v_n)
    dut.GetInputPort("v_ref").FixValue(context, [v_ref])
    context.SetTime(0.5)
    assert _Tick(dut, context)[1] == pytest.approx(-D_F * (v_n - v_ref))
    # Latched: F_d holds F_0 and the damping acts on v_n itself (F_0 / D_f is the
    # creep speed the two balance at).
    _Fix(dut, context, 0.4, 0.0, v_n)
    assert _Tick(dut, context)[1] == pytest.approx(F_0_N - D_F * v_n)
    # Unconnected, v_ref = 0: the damping of the approach as before.
    plain, pctx = _MakeContactLoop(reference_input=True)
    _Fix(plain, pctx, math.inf, 0.0, v_n)
    pctx.SetTime(0.5)
    assert _Tick(plain, pctx)[1] == pytest.approx(-D_F * v_n)
