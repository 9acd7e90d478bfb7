"""SIGTERM handled as Ctrl-C, the signal that ended a run, and a run that ends with its parent.

A console script runs in :func:`TerminateAsInterrupt`: SIGTERM then raises
:class:`Terminated`, a KeyboardInterrupt, wherever Ctrl-C's would be raised,
so a run told to stop either way writes what it logged and exits (130 after
SIGINT, 143 after SIGTERM: :func:`ExitCode`); :func:`SignalName` says which
(``metrics.json``'s ``ended``).

A run that a sweep's worker starts (``grinding.evaluation.studies``) has
``GRINDING_PARENT_PID`` in its environment: :func:`EndWithParent` then
watches its parent and stops the run as SIGTERM would once the parent is
gone (a worker killed with SIGKILL cannot end its children), so no run
outlives the sweep that started it.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Iterator

# The environment variable naming the process a run must not outlive.
PARENT_PID_ENV = "GRINDING_PARENT_PID"


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C's KeyboardInterrupt would be."""

    signal_name = "SIGTERM"


def _RaiseTerminated(signum, frame) -> None:
    raise Terminated()


@contextlib.contextmanager
def TerminateAsInterrupt() -> Iterator[None]:
    """Within the block SIGTERM raises :class:`Terminated` (from the main thread; else a no-op).

    The previous handler is put back after the block.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _RaiseTerminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


_pending: list[KeyboardInterrupt] = []  # interrupts raised in a NotedInterrupts block


@contextlib.contextmanager
def NotedInterrupts() -> Iterator[None]:
    """Within the block Ctrl-C and SIGTERM raise as usual, and are noted too.

    A signal can land while a destructor runs, where Python prints the
    exception and drops it; a loop in the block calls :func:`RaisePending` at
    each turn to raise it again. A SIGINT ignored when the block begins stays
    ignored. From the main thread only (elsewhere a no-op).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def Raise(signum, frame) -> None:
        error = Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()
        _pending.append(error)
        raise error

    signals = [signal.SIGTERM] + ([signal.SIGINT] if signal.getsignal(signal.SIGINT)
                                  is not signal.SIG_IGN else [])
    previous = {s: signal.signal(s, Raise) for s in signals}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        _pending.clear()


def RaisePending() -> None:
    """Raises the interrupt a NotedInterrupts block noted and nobody caught, if any."""
    if _pending:
        error = _pending.pop()
        _pending.clear()
        raise error


def SignalName(interrupt: BaseException) -> str:
    """``SIGTERM`` for :class:`Terminated`, ``SIGINT`` for any other KeyboardInterrupt."""
    return getattr(interrupt, "signal_name", "SIGINT")


def ExitCode(interrupt: BaseException) -> int:
    """A shell's exit code for a process ended by the interrupt: 128 + the signal's number."""
    return 128 + (signal.SIGTERM if SignalName(interrupt) == "SIGTERM" else signal.SIGINT)


def EndWithParent(poll_s: float = 0.5) -> bool:
    """If ``GRINDING_PARENT_PID`` is set: stop this process (SIGTERM) once that parent is gone.

    A daemon thread compares ``os.getppid()`` with it every ``poll_s``; an
    orphan is adopted by another process, so the change is the parent's end.
    The variable is removed from the environment (it is this process's).

    Returns:
        Whether a parent is watched.
    """
    text = os.environ.pop(PARENT_PID_ENV, "")
    if not text.strip().isdigit():
        return False
    parent = int(text)
    threading.Thread(target=_Watch, args=(parent, poll_s), daemon=True,
                     name="end-with-parent").start()
    return True


def _Watch(parent: int, poll_s: float) -> None:
    while os.getppid() == parent:
        time.sleep(poll_s)
    os.kill(os.getpid(), signal.SIGTERM)
