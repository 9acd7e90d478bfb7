"""Where the free-running chain's processes run (grinding.diagrams.free_running)."""

import os

import pytest

from grinding.diagrams.free_running import (
    ControllerPlacement,
    CpuPlan,
    DescribePlacement,
    PinTo,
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
