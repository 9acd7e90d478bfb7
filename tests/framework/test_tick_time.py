"""grinding.framework.tick_time: the time of a rate's last tick."""

import pytest

from grinding.framework.tick_time import TickTime


@pytest.mark.parametrize("t, expected", [(0.0, 0.0), (0.002, 0.002), (0.0039, 0.002),
                                         (0.004 - 1e-12, 0.004), (1.0001, 1.0)])
def test_tick_time_is_the_last_tick_at_or_before_t(t, expected):
    assert TickTime(t, 500.0) == pytest.approx(expected, abs=1e-12)


def test_tick_time_of_another_rate_and_between_ticks():
    assert TickTime(0.0149, 100.0) == pytest.approx(0.01)
    assert TickTime(0.015, 200.0) == pytest.approx(0.015)  # a tick's own time
    assert TickTime(2.5, 1.0) == 2.0
