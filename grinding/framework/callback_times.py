"""The blocks' callback hook: what ``grinding-bench`` times and the tests count.

Every Python LeafSystem of the package declares its callbacks (output
calculations, discrete updates, cache entries, publish events) through
:func:`Timed`. Outside a :class:`CallbackTimes` recording, ``Timed`` returns
the callback itself: nothing is wrapped and nothing is paid. While a
CallbackTimes records (``with CallbackTimes() as times:`` around the building
of a diagram), ``Timed`` returns a wrapper that counts each call of the
callback and adds its wall time to its block's key, ``"group:ClassName"``.
The group is the block's side of the loop: ``station`` for the simulated
cell's and the LCM interface's systems (their classes marked with
:func:`StationBlock`), ``controller`` for everything else. A callback that
evaluates another block's output (a nested callback) is charged its own time
only: the nested block's time goes to the nested block.

This module is the package's lowest layer (it imports nothing of the
package), so every block can use it; it never touches Drake's classes.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable

STATION, CONTROLLER = "station", "controller"

_recording: list[CallbackTimes] = []  # the active recordings, innermost last


def _NoClock() -> float:
    return 0.0


def StationBlock(cls: type) -> type:
    """Marks a block's class as the station's (the simulated cell's or the LCM interface's)."""
    cls.callback_group = STATION
    return cls


def Group(system) -> str:
    """The group of a block: "station" (a :func:`StationBlock`) or "controller"."""
    return getattr(type(system), "callback_group", CONTROLLER)


def Timed(system, callback: Callable) -> Callable:
    """``callback``, or its counted and timed wrapper while a CallbackTimes records.

    Args:
        system: The LeafSystem declaring the callback (its class names the key).
        callback: The callable Drake will call.
    """
    if not _recording:
        return callback
    return _recording[-1].Wrap(f"{Group(system)}:{type(system).__name__}", callback)


class CallbackTimes:
    """Counts and times the callbacks of the blocks built while it records.

    Use as a context manager around the building of a diagram; the counts
    and times accumulate while the diagram runs, wherever that is.

    Args:
        clock: The clock [s] (default ``time.perf_counter``); None counts only.

    Attributes:
        totals: key -> seconds spent in that block's callbacks (exclusive).
        calls: key -> number of calls (nested calls of the same block count once).
    """

    def __init__(self, clock: Callable[[], float] | None = time.perf_counter):
        self.totals: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._clock = clock
        self._stack: list[list] = []  # [key, start, time of nested other-block callbacks]

    def __enter__(self) -> CallbackTimes:
        _recording.append(self)
        return self

    def __exit__(self, *exc) -> None:
        _recording.remove(self)

    def Wrap(self, key: str, callback: Callable) -> Callable:
        """The wrapper of ``callback`` charged to ``key``."""
        stack, totals, calls = self._stack, self.totals, self.calls
        clock = self._clock if self._clock is not None else _NoClock

        def timed(*args):
            if stack and stack[-1][0] == key:  # the same block, nested: one call
                return callback(*args)
            frame = [key, clock(), 0.0]
            stack.append(frame)
            try:
                return callback(*args)
            finally:
                stack.pop()
                elapsed = clock() - frame[1]
                totals[key] += elapsed - frame[2]
                calls[key] += 1
                if stack:
                    stack[-1][2] += elapsed

        return timed

    def GroupTotal(self, group: str) -> float:
        """Seconds spent so far in the callbacks of ``group``'s blocks."""
        prefix = group + ":"
        return sum(v for k, v in self.totals.items() if k.startswith(prefix))

    def GroupCalls(self, group: str) -> int:
        """The number of callbacks of ``group``'s blocks so far."""
        prefix = group + ":"
        return sum(v for k, v in self.calls.items() if k.startswith(prefix))
