"""Latency statistics in bounded memory, against numpy's percentiles; the GC freeze."""

import gc
import math

import numpy as np
import pytest

from grinding.hardware.latency import FrozenGc, LatencyHistogram


def test_quantiles_are_within_one_percent_above_numpys(rng):
    samples = rng.lognormal(mean=np.log(1e-3), sigma=0.8, size=20000)
    h = LatencyHistogram()
    for x in samples:
        h.Add(x)
    assert h.count == samples.size
    assert h.max_s == samples.max() and h.mean_s == pytest.approx(samples.mean(), rel=1e-9)
    for q in (0.0, 0.5, 0.9, 0.99, 0.999, 1.0):
        exact = np.quantile(samples, q, method="inverted_cdf")
        assert exact <= h.Quantile(q) <= exact * 1.0101, q
    summary = h.Summary()
    assert summary["p99_s"] == h.Quantile(0.99) and summary["count"] == 20000


def test_memory_does_not_grow_with_the_samples():
    h = LatencyHistogram()
    size = h.counts.nbytes
    for k in range(10000):
        h.Add(1e-6 * (1 + k % 500))
    assert h.counts.nbytes == size


def test_edge_values_and_the_empty_histogram():
    h = LatencyHistogram()
    assert math.isnan(h.Quantile(0.5)) and math.isnan(h.max_s) and math.isnan(h.mean_s)
    for x in (0.0, -1.0, math.nan, math.inf, 1e-12, 1e6):
        h.Add(x)
    assert h.count == 6 and h.max_s == 1e6
    assert h.Quantile(0.5) == pytest.approx(1e-7)  # the non-positive and tiny ones


def test_a_window_is_the_samples_since_a_copy():
    h = LatencyHistogram()
    for _ in range(100):
        h.Add(1e-3)
    earlier = h.Copy()
    for _ in range(10):
        h.Add(5e-3)
    window = h.Since(earlier)
    assert window.count == 10 and window.Quantile(0.5) == pytest.approx(5e-3, rel=0.011)
    assert window.max_s == pytest.approx(5e-3, rel=0.011) and window.max_s <= h.max_s
    assert earlier.count == 100  # the copy is independent
    with pytest.raises(ValueError, match="earlier copy"):
        earlier.Since(h)


def test_the_freeze_holds_the_living_objects_until_the_end():
    before = gc.get_freeze_count()
    with FrozenGc():
        assert gc.get_freeze_count() > max(1000, before)
        assert len(gc.get_objects()) < gc.get_freeze_count()
        made_inside = [[] for _ in range(10)]
        assert any(x is made_inside for x in gc.get_objects())  # collected as usual
    assert gc.get_freeze_count() == 0  # handed back to the collector


def test_gc_pauses_are_recorded_by_generation_until_closed():
    from grinding.hardware.latency import GcPauses

    pauses = GcPauses()
    try:
        gc.collect()
        taken = pauses.Take()
        assert taken["gen2"]["count"] >= 1 and taken["gen2"]["max_s"] > 0
        assert pauses.Take()["gen2"]["count"] == 0  # since the last Take
    finally:
        pauses.Close()
    gc.collect()
    assert pauses.Take()["gen2"]["count"] == 0
