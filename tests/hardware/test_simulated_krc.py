"""grinding.hardware.simulated_krc: the simulated KRC's link quality and a poor link's losses
(its lockstep runs against the bridge: tests/hardware/test_fri_bridge.py)."""

import numpy as np
import pytest

from grinding.hardware import fri_packets as fri
from grinding.hardware.simulated_krc import (
    BAD_MISS_RATE,
    OK_MISS_RATE,
    LinkImpairment,
    QualityFromMissRate,
)


@pytest.mark.parametrize("rate, quality", [
    (0.0, fri.QUALITY_PERFECT), (0.01, fri.QUALITY_OK), (OK_MISS_RATE, fri.QUALITY_OK),
    (OK_MISS_RATE + 0.01, fri.QUALITY_BAD), (BAD_MISS_RATE, fri.QUALITY_BAD),
    (BAD_MISS_RATE + 0.01, fri.QUALITY_UNACCEPTABLE), (1.0, fri.QUALITY_UNACCEPTABLE)])
def test_the_quality_falls_with_the_miss_rate(rate, quality):
    assert QualityFromMissRate(rate) == quality


def test_bursts_lose_their_packets_every_period_after_the_first():
    link = LinkImpairment(burst_length=3, burst_every=10)
    lost = [cycle for cycle in range(35) if not link(cycle, np.zeros(1))]
    assert lost == [10, 11, 12, 20, 21, 22, 30, 31, 32]
    assert link.dropped == 9


def test_random_loss_has_its_probability_and_its_seed():
    a, b = LinkImpairment(loss=0.2, seed=3), LinkImpairment(loss=0.2, seed=3)
    drops = [a.Drops(k) for k in range(5000)]
    assert drops == [b.Drops(k) for k in range(5000)]
    assert np.mean(drops) == pytest.approx(0.2, abs=0.02) and a.dropped == sum(drops)
    assert LinkImpairment().Delay() == 0.0
    jitter = LinkImpairment(jitter_s=0.001, seed=1)
    delays = [jitter.Delay() for _ in range(200)]
    assert 0.0 <= min(delays) and max(delays) <= 0.001 and np.std(delays) > 1e-4


@pytest.mark.parametrize("kwargs, match", [({"loss": 1.0}, "loss must be in"),
                                           ({"burst_length": 5, "burst_every": 5},
                                            "burst_every must exceed")])
def test_an_impossible_link_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LinkImpairment(**kwargs)
