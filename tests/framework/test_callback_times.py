"""grinding.framework.callback_times: the blocks' callbacks counted and timed by group."""

import pytest
from pydrake.systems.framework import LeafSystem

from grinding.framework.callback_times import (
    CONTROLLER,
    STATION,
    CallbackTimes,
    Group,
    StationBlock,
    Timed,
)


class _FakeClock:
    """A clock [s] that moves only when a block says it spent time: no wall clock."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


CLOCK = _FakeClock()


class _Sleeper(LeafSystem):
    """A block whose output takes a known time (on CLOCK) and evaluates another timed block."""

    def __init__(self, seconds, inner=None):
        super().__init__()
        self._seconds, self._inner = seconds, inner
        self.DeclareVectorOutputPort("y", 1, Timed(self, self._calc), prerequisites_of_calc={
            self.time_ticket()})

    def _calc(self, context, out):
        CLOCK.now += self._seconds
        if self._inner is not None:
            system, ctx = self._inner
            system.get_output_port().Eval(ctx)
        out.SetAtIndex(0, 1.0)


@StationBlock
class _StationSleeper(_Sleeper):
    """The same, as a block of the station (keyed "station:")."""


def test_callback_times_group_and_exclude_nested_callbacks():
    times = CallbackTimes(clock=CLOCK)
    with times:
        inner = _StationSleeper(0.02)
        outer = _Sleeper(0.01, (inner, inner.CreateDefaultContext()))
    untimed = _Sleeper(0.01)  # built outside the recording: not wrapped
    outer.get_output_port().Eval(outer.CreateDefaultContext())
    untimed.get_output_port().Eval(untimed.CreateDefaultContext())
    assert times.GroupTotal("station") == pytest.approx(0.02)
    assert times.GroupTotal("controller") == pytest.approx(0.01)  # the nested 20 ms excluded
    assert times.GroupCalls("controller") == 1 and times.GroupCalls("station") == 1
    assert set(times.totals) == {"controller:_Sleeper", "station:_StationSleeper"}
    # Outside a recording the hook hands back the callback itself: nothing is paid.
    block = _Sleeper(0.0)
    assert Timed(block, block._calc) == block._calc
    # Counting only (no clock).
    counts = CallbackTimes(clock=None)
    with counts:
        counted = _Sleeper(0.0)
    context = counted.CreateDefaultContext()
    for t in (0.0, 0.1, 0.2):
        context.SetTime(t)
        counted.get_output_port().Eval(context)
    assert counts.calls["controller:_Sleeper"] == 3 and counts.GroupTotal("controller") == 0.0


def test_a_block_is_the_controllers_unless_marked_the_stations():
    assert Group(_Sleeper(0.0)) == CONTROLLER and Group(_StationSleeper(0.0)) == STATION


def test_recordings_nest_and_the_innermost_counts():
    outer, inner = CallbackTimes(clock=None), CallbackTimes(clock=None)
    with outer:
        with inner:
            block = _Sleeper(0.0)
        other = _Sleeper(0.0)
    for system in (block, other):
        system.get_output_port().Eval(system.CreateDefaultContext())
    assert dict(inner.calls) == {"controller:_Sleeper": 1}
    assert dict(outer.calls) == {"controller:_Sleeper": 1}
