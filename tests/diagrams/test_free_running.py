"""Where the free-running chain's processes run (grinding.diagrams.free_running)."""

import os

import pytest

from grinding.diagrams.free_running import (
    KEPT_REPORTS,
    ControllerPlacement,
    CpuPlan,
    DescribePlacement,
    PinTo,
    RearmingOperator,
    _Child,
)


def test_the_controller_gets_the_last_cpu_alone_and_the_children_the_others():
    assert CpuPlan({0, 1}) == ({1}, {0})
    assert CpuPlan([3, 0, 2, 1]) == ({3}, {0, 1, 2})
    assert CpuPlan({5}) is None and CpuPlan(()) is None  # nothing to pin on one CPU


def test_pinning_to_nothing_leaves_the_process_where_it_is():
    before = os.sched_getaffinity(0)
    assert PinTo(None) == "any" and PinTo(set()) == "any"
    assert os.sched_getaffinity(0) == before


def test_the_controller_placement_ends_with_its_block():
    before = os.sched_getaffinity(0)
    policy, nice = os.sched_getscheduler(0), os.getpriority(os.PRIO_PROCESS, 0)
    cpu = max(before)
    with ControllerPlacement({cpu}) as placed:
        assert placed.priority in ("fifo", "nice -10", "none")
        if placed.cpus != "any":
            assert os.sched_getaffinity(0) == {cpu} and placed.cpus == str(cpu)
        if placed.priority == "fifo":
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
    assert os.sched_getaffinity(0) == before
    assert os.sched_getscheduler(0) == policy
    assert os.getpriority(os.PRIO_PROCESS, 0) == nice


def test_the_placement_ends_even_when_the_run_raises():
    before = os.sched_getaffinity(0)
    with pytest.raises(RuntimeError), ControllerPlacement({max(before)}):
        raise RuntimeError("the run failed")
    assert os.sched_getaffinity(0) == before


def test_a_placement_reads_as_a_sentence():
    text = DescribePlacement({"controller": {"priority": "fifo", "cpus": "1"},
                              "bridge": {"priority": "fifo", "cpus": "0"},
                              "krc": {"priority": "none", "cpus": "any"}})
    assert text == ("placement: the controller fifo on CPU 1, the bridge fifo on CPU 0, "
                    "the KRC normal priority on any CPU")
    assert "the KRC normal priority on any CPU" in DescribePlacement({})


class _Chain:
    """What RearmingOperator reads and calls: the bridge's events and Rearm."""

    def __init__(self):
        self.bridge = type("Bridge", (), {"events": []})()
        self.rearms = 0

    def Rearm(self):
        self.rearms += 1


def test_the_operator_rearms_once_per_hold_after_its_delay():
    now = [100.0]
    started = []
    chain = _Chain()
    operator = RearmingOperator(0.2, on_start=lambda: started.append(now[0]),
                                clock=lambda: now[0])
    operator(chain)
    assert started == [100.0] and chain.rearms == 0
    chain.bridge.events.append({"t": 100.0, "state": "ARMED"})
    chain.bridge.events.append({"t": 100.5, "state": "HOLD"})
    now[0] = 100.6
    operator(chain)
    assert chain.rearms == 0  # 0.1 s after the hold: not yet
    now[0] = 100.71
    operator(chain)
    operator(chain)
    assert chain.rearms == 1 and operator.rearms == 1 and started == [100.0]
    # A hold the bridge left by itself (armed again) is not re-armed.
    chain.bridge.events.append({"t": 101.0, "state": "HOLD"})
    chain.bridge.events.append({"t": 101.05, "state": "ARMED"})
    now[0] = 102.0
    operator(chain)
    assert chain.rearms == 1


class _Pipe:
    """A child's end of the pipe, as _Child reads it: these messages, then nothing."""

    def __init__(self, messages):
        self._messages = list(messages)

    def poll(self, timeout=0.0):
        return bool(self._messages)

    def recv(self):
        return self._messages.pop(0)

    def close(self):
        pass


def test_a_child_keeps_its_latest_reports_and_every_event():
    child = _Child(os.getpid, "a child that ends at once")  # (its process fails: no matter)
    child.Stop(10.0)
    n = KEPT_REPORTS + 25
    child.conn = _Pipe([("stats", {"t": float(i)}) for i in range(n)]
                       + [("event", {"t": 1.0, "state": "HOLD"})] * 3)
    child.Drain()
    assert len(child.stats) == KEPT_REPORTS
    assert child.stats[-1]["t"] == n - 1 and child.stats[0]["t"] == n - KEPT_REPORTS
    assert len(child.events) == 3
