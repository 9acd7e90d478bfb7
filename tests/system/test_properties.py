"""Property-based tests (hypothesis) of the controller's pure-math functions.

For random valid inputs: outputs finite, S_f in [0, 1], S_f + S_v = 1,
saturated torques within their limits, and the safety supervisor's commands
never NaN, whatever it is fed.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from grinding.control.force_loop import FilteredReference, ForceCommand, ForceReference
from grinding.control.opspace import HybridForce, SaturateTorque, SelectionMatrices
from grinding.control.safety import InitialState, SafeCommands, SupervisorInputs, WithFields
from grinding.control.transition import ForceSelection, TransitionRate, VelocitySelection
from grinding.control.wrist_impedance import SphericalWristAngles

SETTINGS = settings(max_examples=150, deadline=None)
finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)
positive = st.floats(min_value=1e-3, max_value=1e3)
fraction = st.floats(min_value=1e-6, max_value=1.0 - 1e-6)


@st.composite
def transitions(draw):
    """(S_f_final, D_final, D_initial): 0 < S_f_final < 1, 0 <= D_final < D_initial."""
    S_f_final = draw(fraction)
    D_final = draw(st.floats(min_value=0.0, max_value=0.1))
    D_initial = D_final + draw(st.floats(min_value=1e-4, max_value=0.5))
    return S_f_final, D_final, D_initial


@SETTINGS
@given(transitions(), st.floats(min_value=-1.0, max_value=10.0))
def test_force_selection_is_a_fraction_and_S_v_its_complement(tr, D_wall):
    S_f = ForceSelection(D_wall, *tr)
    S_v = VelocitySelection(S_f)
    assert math.isfinite(S_f) and 0.0 <= S_f <= 1.0
    assert 0.0 <= S_v <= 1.0
    assert math.isclose(S_f + S_v, 1.0, rel_tol=0.0, abs_tol=1e-15)
    assert TransitionRate(*tr) < 0.0


@SETTINGS
@given(transitions(), st.floats(min_value=-0.1, max_value=1.0),
       st.floats(min_value=0.0, max_value=0.1))
def test_force_selection_is_monotone_and_hits_its_ends(tr, D, step):
    S_f_final, D_final, D_initial = tr
    assert ForceSelection(D + step, *tr) <= ForceSelection(D, *tr)
    assert ForceSelection(D_final, *tr) == 1.0
    assert math.isclose(ForceSelection(D_initial, *tr), S_f_final, rel_tol=1e-9)


def _unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 1e-6 else np.array([0.0, 0.0, 1.0])


@SETTINGS
@given(st.floats(min_value=0.0, max_value=1.0), arrays(float, 3, elements=finite))
def test_selection_matrices_split_the_identity(s, v):
    n = _unit(v)
    S_f, S_v = SelectionMatrices(s, n)
    assert np.all(np.isfinite(S_f)) and np.all(np.isfinite(S_v))
    np.testing.assert_allclose(S_f + S_v, np.eye(3), atol=1e-12)
    eig_f, eig_v = np.linalg.eigvalsh(S_f), np.linalg.eigvalsh(S_v)
    assert np.all(eig_f >= -1e-12) and np.all(eig_f <= 1 + 1e-12)
    assert np.all(eig_v >= -1e-12) and np.all(eig_v <= 1 + 1e-12)
    np.testing.assert_allclose(S_f @ n, s * n, atol=1e-12)


@SETTINGS
@given(arrays(float, 7, elements=st.floats(min_value=-1e6, max_value=1e6)),
       arrays(float, 7, elements=positive))
def test_saturated_torques_stay_within_the_limits(tau, limits):
    out = SaturateTorque(tau, limits)
    assert np.all(np.isfinite(out)) and np.all(np.abs(out) <= limits)
    inside = np.abs(tau) <= limits
    np.testing.assert_array_equal(out[inside], tau[inside])
    np.testing.assert_array_equal(np.sign(out[~inside]), np.sign(tau[~inside]))


@SETTINGS
@given(arrays(float, (3, 3), elements=st.floats(-2.0, 2.0)), st.floats(0.0, 1.0),
       arrays(float, 3, elements=finite), arrays(float, 3, elements=finite),
       arrays(float, 3, elements=finite), arrays(float, 3, elements=finite))
def test_hybrid_force_is_finite_and_splits_by_the_selection(A, s, normal, alpha, F, mu):
    Lambda = A @ A.T + 0.5 * np.eye(3)  # symmetric positive definite
    S_f, S_v = SelectionMatrices(s, _unit(normal))
    h = HybridForce(Lambda, S_v, alpha, S_f, F, mu)
    assert np.all(np.isfinite(h))
    np.testing.assert_allclose(h, Lambda @ S_v @ alpha + S_f @ F + mu, rtol=1e-9, atol=1e-6)
    I3 = np.eye(3)
    np.testing.assert_allclose(HybridForce(Lambda, I3, alpha, 0 * I3, F, mu),
                               Lambda @ alpha + mu, rtol=1e-9, atol=1e-6)


@st.composite
def references(draw):
    """(t, t_impact, F_final, w, F_0) with F_0 in [0, F_final]."""
    F_final = draw(st.floats(min_value=0.0, max_value=500.0))
    F_0 = draw(st.floats(min_value=0.0, max_value=1.0)) * F_final
    w = draw(st.floats(min_value=0.0, max_value=5.0))
    t_impact = draw(st.one_of(st.just(math.inf), st.floats(min_value=0.0, max_value=50.0)))
    t = draw(st.floats(min_value=0.0, max_value=100.0))
    return t, t_impact, F_final, w, F_0


@SETTINGS
@given(references())
def test_force_reference_is_finite_and_within_its_range(ref):
    t, t_impact, F_final, w, F_0 = ref
    F_d = ForceReference(*ref)
    assert math.isfinite(F_d)
    assert 0.0 <= F_d <= F_final + 1e-9
    if t > t_impact + w:
        assert F_d == F_final
    if not t > t_impact:
        assert F_d == 0.0


@SETTINGS
@given(references(), st.floats(min_value=0.0, max_value=100.0),
       st.floats(min_value=1e-3, max_value=1.0))
def test_filtered_reference_is_a_mean_of_the_reference(ref, contact_delay, window):
    t, t_impact, F_final, w, F_0 = ref
    t_contact = t_impact + contact_delay if math.isfinite(t_impact) else contact_delay
    H = FilteredReference(t, t_impact, t_contact, F_final, w, F_0, window)
    assert math.isfinite(H)
    assert -1e-6 * max(1.0, F_final) <= H <= F_final * (1 + 1e-9) + 1e-6
    if not t > t_contact:
        assert H == 0.0


@SETTINGS
@given(finite, finite, st.floats(0.0, 10.0), st.floats(0.0, 1e4), finite,
       st.one_of(st.none(), finite))
def test_force_command_is_finite_and_linear(F_d, F_res, K_PF, D_f, v_n, F_ref):
    F_cmd = ForceCommand(F_d, F_res, K_PF, D_f, v_n, F_ref)
    assert math.isfinite(F_cmd)
    ref = F_d if F_ref is None else F_ref
    assert math.isclose(F_cmd, F_d + K_PF * (ref - F_res) - D_f * v_n,
                        rel_tol=1e-9, abs_tol=1e-6)


def _Rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _Ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


angle = st.floats(min_value=-math.pi, max_value=math.pi)


@SETTINGS
@given(angle, st.floats(min_value=0.05, max_value=math.pi - 0.05), angle,
       arrays(float, 3, elements=angle))
def test_spherical_wrist_angles_reproduce_the_orientation(q5, q6, q7, near):
    # Independent: the LWR wrist R_BL7 = Rz(q5) Ry(-q6) Rz(q7), built here by hand.
    q6 = q6 if near[1] >= 0 else -q6
    R = _Rz(q5) @ _Ry(-q6) @ _Rz(q7)
    q = SphericalWristAngles(R, near)
    assert np.all(np.isfinite(q))
    np.testing.assert_allclose(_Rz(q[0]) @ _Ry(-q[1]) @ _Rz(q[2]), R, atol=1e-9)
    assert np.all(np.abs(q - near) <= math.pi + 1e-9)  # each the copy nearest to q_near


vector7 = arrays(float, 7, elements=st.one_of(finite, st.just(math.nan), st.just(math.inf)))


@SETTINGS
@given(st.integers(0, 4), vector7, vector7, vector7, vector7, vector7,
       arrays(float, 7, elements=finite), st.booleans())
@pytest.mark.slow
def test_safe_commands_are_never_non_finite(mode, q_cmd, tau, k, d, q_valid, q_target, act):
    x = WithFields(InitialState(np.zeros(7)), mode=float(mode),
                   q_valid=np.nan_to_num(q_valid), q_target=q_target)
    u = SupervisorInputs(
        t=1.0, q=q_valid, v=np.zeros(7), wrench=np.zeros(6), F_normal=0.0, F_filtered=0.0,
        F_cmd=0.0, F_d=0.0, D_wall=0.0, t_impact=math.inf, t_contact=math.inf,
        approach_stop=None, q_cmd=q_cmd, tau_cmd=tau, k_cmd=k, d_cmd=d)
    out = SafeCommands(x, u, np.full(7, 1000.0), np.full(7, 0.7), act=act)
    assert all(np.all(np.isfinite(c)) for c in out)


def test_strict_json_nulls_non_finite_values_at_any_depth(tmp_path):
    import json

    from grinding.evaluation.metrics import StrictJson, WriteStrictJson

    value = {"a": math.nan, "b": [1.0, math.inf, {"c": -math.inf}], "d": np.float64(2.5),
             "e": np.int64(3), "f": np.bool_(True), "g": (np.nan, "x")}
    expected = {"a": None, "b": [1.0, None, {"c": None}], "d": 2.5, "e": 3, "f": True,
                "g": [None, "x"]}
    assert StrictJson(value) == expected
    WriteStrictJson(tmp_path / "v.json", value)
    assert json.loads((tmp_path / "v.json").read_text()) == expected
