"""The transition's D_wall estimate (ours): grinding.control.force_sensing.WallDistanceEstimate.

The measured D_wall (the geometric one plus noise, or the camera's) is fused
with the distance the arm's kinematics give: its noise is averaged, the arm's
motion is carried without lag.
"""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from conftest import quiet_scenario
from grinding.control.force_sensing import WallDistanceEstimate, WallOffsetStep
from grinding.model.cell_model import DiscWallDistance, WallFacePose

RATE_HZ = 500.0


def test_the_offset_is_the_mean_then_an_exponential_average():
    offset, k = math.nan, 0
    innovations = [0.001, -0.002, 0.0005]
    for e in innovations:
        offset, k = WallOffsetStep(offset, k, 0.05 + e, 0.05, 50)
    assert k == 3 and offset == pytest.approx(np.mean(innovations))
    # A lost measurement keeps the offset; none yet: no offset.
    assert WallOffsetStep(offset, k, math.nan, 0.04, 50) == (offset, k)
    assert math.isnan(WallOffsetStep(0.0, 0, math.inf, 0.04, 50)[0])
    # Past n samples, an exponential average over n.
    assert WallOffsetStep(0.0, 200, 0.051, 0.05, 50)[0] == pytest.approx(0.001 / 50)


def _Estimate(scenario, tau=0.1):
    """The estimate alone, its three inputs exported (fixed by each test)."""
    builder = DiagramBuilder()
    dut = builder.AddNamedSystem("dut", WallDistanceEstimate(scenario, tau, RATE_HZ))
    for name in ("D_measured", "p_disc_W", "tool_axis_W"):
        builder.ExportInput(dut.GetInputPort(name), name)
    builder.ExportOutput(dut.GetOutputPort("D_wall"), "D_wall")
    return builder.Build()


def _Fix(diagram, context, D_measured, p_disc, axis):
    diagram.GetInputPort("D_measured").FixValue(context, [D_measured])
    diagram.GetInputPort("p_disc_W").FixValue(context, np.asarray(p_disc, float))
    diagram.GetInputPort("tool_axis_W").FixValue(context, np.asarray(axis, float))


def test_the_estimate_averages_the_noise_and_carries_the_motion_without_lag():
    s = quiet_scenario()
    X_WP = WallFacePose(s.wall)
    n_W, p_WP = X_WP.rotation().matrix()[:, 2], X_WP.translation()
    R, axis = s.tool.disc_diameter_m / 2, -n_W
    rng = np.random.default_rng(3)
    sigma, offset, v = 0.001, 0.0007, 0.05  # 1 mm noise, the wall 0.7 mm nearer, 50 mm/s
    diagram = _Estimate(s)
    context = diagram.CreateDefaultContext()
    simulator = Simulator(diagram, context)
    errors, raw = [], []
    for k in range(400):
        t = k / RATE_HZ
        p = p_WP + (0.08 - v * t) * n_W
        truth = DiscWallDistance(p, axis, R, p_WP, n_W) - offset
        measured = truth + sigma * rng.standard_normal()
        _Fix(diagram, context, measured, p, axis)
        simulator.AdvanceTo(t)
        D_hat = diagram.GetOutputPort("D_wall").Eval(context)[0]
        if k >= 100:  # past the first averages
            errors.append(D_hat - truth)
            raw.append(measured - truth)
    errors = np.array(errors)
    # Its noise: the measurement's over about sqrt(2 n) (n = 50 ticks), no bias though
    # the disc moved 80 mm toward the wall meanwhile (no lag).
    assert np.std(errors) == pytest.approx(np.std(raw) / math.sqrt(2 * 50), rel=0.35)
    assert abs(np.mean(errors)) < 3 * sigma / math.sqrt(2 * 50)
    assert np.std(errors) < 0.2 * np.std(raw)


def test_the_estimate_answers_its_tick_once_and_follows_the_tilt():
    s = quiet_scenario()
    X_WP = WallFacePose(s.wall)
    n_W, p_WP = X_WP.rotation().matrix()[:, 2], X_WP.translation()
    p = p_WP + 0.01 * n_W
    tilted = -n_W * math.cos(0.02) + X_WP.rotation().matrix()[:, 0] * math.sin(0.02)
    diagram = _Estimate(s)
    context = diagram.CreateDefaultContext()
    kinematic = DiscWallDistance(p, tilted, s.tool.disc_diameter_m / 2, p_WP, n_W)
    _Fix(diagram, context, kinematic + 0.002, p, tilted)
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(0.0)
    first = diagram.GetOutputPort("D_wall").Eval(context)[0]
    assert first == pytest.approx(kinematic + 0.002)  # the tilted rim's distance + offset
    # Read again between ticks (after the tick's update), with another measurement:
    # the same tick's answer, not a second step.
    diagram.GetInputPort("D_measured").FixValue(context, [kinematic + 0.004])
    simulator.AdvanceTo(0.001)
    assert diagram.GetOutputPort("D_wall").Eval(context)[0] == pytest.approx(first)
    simulator.AdvanceTo(0.002)  # the next tick averages it in
    assert diagram.GetOutputPort("D_wall").Eval(context)[0] == pytest.approx(
        kinematic + 0.003)


def test_the_estimate_refuses_a_time_constant_of_zero():
    s = quiet_scenario()
    with pytest.raises(ValueError, match="time_constant_s"):
        WallDistanceEstimate(s, 0.0, RATE_HZ)
