"""grinding.config.interrupts: SIGTERM as Ctrl-C, runs that end with their parent, and the
interrupts a destructor swallows."""

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from conftest import Alive, WaitFor
from grinding.config.interrupts import (
    PARENT_PID_ENV,
    ExitCode,
    SignalName,
    TerminateAsInterrupt,
    Terminated,
)


def test_end_with_parent_watches_nothing_without_a_parent_pid(monkeypatch):
    from grinding.config.interrupts import EndWithParent

    monkeypatch.delenv(PARENT_PID_ENV, raising=False)
    assert EndWithParent() is False
    monkeypatch.setenv(PARENT_PID_ENV, "not a pid")
    assert EndWithParent() is False
    assert PARENT_PID_ENV not in os.environ  # this process's: taken out either way


def test_sigterm_is_raised_as_an_interrupt_and_named():
    before = signal.getsignal(signal.SIGTERM)
    with TerminateAsInterrupt():
        with pytest.raises(Terminated) as info:
            os.kill(os.getpid(), signal.SIGTERM)
            signal.pause()  # pragma: no cover (the handler raises first)
    assert isinstance(info.value, KeyboardInterrupt)
    assert SignalName(info.value) == "SIGTERM" and ExitCode(info.value) == 143
    assert SignalName(KeyboardInterrupt()) == "SIGINT" and ExitCode(KeyboardInterrupt()) == 130
    assert signal.getsignal(signal.SIGTERM) == before  # put back


def test_a_run_ends_when_the_process_that_started_it_is_gone(tmp_path):
    """A middle process starts a child watching it (GRINDING_PARENT_PID), then dies at once:
    the orphan stops itself as SIGTERM would (its handler writes a file)."""
    done = tmp_path / "ended"
    child = textwrap.dedent(f"""
        import signal, sys, time
        from grinding.config.interrupts import EndWithParent, TerminateAsInterrupt
        with TerminateAsInterrupt():
            assert EndWithParent(poll_s=0.05)
            print("watching", flush=True)
            try:
                time.sleep(600)
            except KeyboardInterrupt as e:
                open({str(done)!r}, "w").write(type(e).__name__)
    """)
    middle = textwrap.dedent(f"""
        import os, subprocess, sys
        env = dict(os.environ, {PARENT_PID_ENV}=str(os.getpid()))
        p = subprocess.Popen([sys.executable, "-c", {child!r}], env=env, stdout=subprocess.PIPE,
                             text=True)
        assert p.stdout.readline().strip() == "watching"
        print(p.pid, flush=True)
        os._exit(0)
    """)
    out = subprocess.run([sys.executable, "-c", middle], capture_output=True, text=True,
                         timeout=300)
    orphan = int(out.stdout.split()[0])
    WaitFor(done.is_file, "the orphan to stop itself")
    assert done.read_text() == "Terminated"
    WaitFor(lambda: not Alive(orphan), "the orphan to end")


def test_an_interrupt_a_destructor_swallows_is_raised_again():
    """Ctrl-C landing in a destructor is printed and dropped by Python; the study's loop
    raises it again (a sweep ran on to its end after one)."""
    import gc

    from grinding.config.interrupts import NotedInterrupts, RaisePending

    class SignalsWhenCollected:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with NotedInterrupts():
            obj = SignalsWhenCollected()
            del obj  # the KeyboardInterrupt is raised in __del__ and dropped
            gc.collect()
            with pytest.raises(KeyboardInterrupt):
                RaisePending()
            RaisePending()  # raised once: nothing pending now
    finally:
        signal.signal(signal.SIGINT, previous)
