"""A VectorLogSink spooled to disk gives back exactly what it logged, in bounded memory."""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Sine

from grinding.hardware.signal_spool import SignalSpool


def _logged_sine(period_s: float):
    builder = DiagramBuilder()
    sine = builder.AddSystem(Sine(np.ones(3), np.array([1.0, 2.0, 3.0]), np.zeros(3)))
    logger = LogVectorOutput(sine.get_output_port(0), builder, period_s)
    return builder.Build(), logger


def test_the_spool_holds_every_sample_and_the_sink_at_most_a_period(tmp_path):
    diagram, logger = _logged_sine(0.01)
    reference_diagram, reference_logger = _logged_sine(0.01)
    sim, ref = Simulator(diagram), Simulator(reference_diagram)
    spool = SignalSpool(logger, tmp_path / "signals.f8", period_s=0.5)
    most = 0
    for k in range(1, 301):
        sim.AdvanceTo(0.01 * k)
        spool.MaybeDrain(sim.get_context())
        most = max(most, logger.FindLog(sim.get_context()).num_samples())
    ref.AdvanceTo(3.0)
    spool.Drain(sim.get_context())
    data, times = spool.Load()
    expected = reference_logger.FindLog(ref.get_context())
    np.testing.assert_array_equal(times, expected.sample_times())
    np.testing.assert_array_equal(data, expected.data())
    assert most <= 51  # half a second of 10 ms samples, and the one that ends it
    view, view_times = spool.Load(mmap=True)
    np.testing.assert_array_equal(np.asarray(view[:, 100:110]), expected.data()[:, 100:110])
    assert view_times[-1] == times[-1]
    spool.Close(delete=True)
    assert not (tmp_path / "signals.f8").exists()


def test_an_empty_spool_loads_empty_arrays(tmp_path):
    diagram, logger = _logged_sine(0.01)
    spool = SignalSpool(logger, tmp_path / "s.f8")
    data, times = spool.Load()
    assert data.shape == (3, 0) and times.shape == (0,)
    spool.Close()
