"""The clock of a block that runs at a rate: the time of its last tick.

A block evaluated between its ticks answers with the last tick's time, so
its output is the one of that tick (:func:`TickTime`). Like the rest of
``grinding.framework``, it imports nothing of the package.
"""

from __future__ import annotations

import math


def TickTime(t: float, rate_hz: float) -> float:
    """The time of the last tick of a ``rate_hz`` clock at or before t (ticks at k / rate_hz).

    A tick's own time (within 1e-6 of a period, the event times' rounding)
    is its own: a block evaluated between ticks uses the last tick's time.
    """
    return math.floor(t * rate_hz + 1e-6) / rate_hz
