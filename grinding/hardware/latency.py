"""Timing on the hardware path: latency statistics in bounded memory, and the GC freeze.

A run on the arm lasts hours: at 500 Hz a list of one float per FRI cycle
grows by 30 MB an hour and per process, for each statistic. ``LatencyHistogram``
keeps a fixed-size histogram instead (log-spaced bins, 1 % wide), from which
the count, mean, exact maximum and any quantile (to within 1 %) follow.

``FrozenGc`` moves everything alive after the set-up into the garbage
collector's permanent generation: a full collection then no longer walks the
diagrams' tens of thousands of objects (measured here: 30-70 ms for the
loopback's 60 000, 15-35 cycles of 2 ms; 1 ms once frozen). ``GcPauses``
measures the collector's pauses, for the benchmarks that show it.
"""

from __future__ import annotations

import contextlib
import gc
import math
import time
from collections.abc import Iterator

import numpy as np

_LOWEST_S = 1e-7  # the first bin's upper edge [s]
_RATIO = 1.01  # each bin's upper edge over its lower edge
_BINS = int(math.ceil(math.log(1e2 / _LOWEST_S) / math.log(_RATIO))) + 1  # to 100 s
_LOG_RATIO = math.log(_RATIO)


def _UpperEdge(index: int) -> float:
    return _LOWEST_S * _RATIO**index


class LatencyHistogram:
    """Durations [s] counted in 1 %-wide log-spaced bins from 0.1 us to 100 s.

    Quantiles are the upper edge of the bin that holds them (never above the
    exact maximum), so they over-state by at most 1 %.

    Attributes:
        count: Samples added.
        total_s: Their sum [s].
        max_s: The largest [s] (NaN while empty).
    """

    def __init__(self):
        self.counts = np.zeros(_BINS, np.int64)
        self.count = 0
        self.total_s = 0.0
        self.max_s = math.nan

    def Add(self, seconds: float) -> None:
        """Counts one duration [s] (a non-finite or negative one as 0)."""
        x = float(seconds)
        if not (x > 0.0 and math.isfinite(x)):
            x = 0.0
        i = 0 if x <= _LOWEST_S else min(_BINS - 1, math.ceil(math.log(x / _LOWEST_S) / _LOG_RATIO))
        self.counts[i] += 1
        self.count += 1
        self.total_s += x
        if not x <= self.max_s:  # also when max_s is NaN
            self.max_s = x

    def Copy(self) -> LatencyHistogram:
        """An independent copy."""
        other = LatencyHistogram()
        other.counts = self.counts.copy()
        other.count, other.total_s, other.max_s = self.count, self.total_s, self.max_s
        return other

    def Since(self, earlier: LatencyHistogram) -> LatencyHistogram:
        """The samples added after ``earlier`` (a ``Copy`` of this one); its
        maximum is the upper edge of its highest bin (within 1 %)."""
        window = LatencyHistogram()
        window.counts = self.counts - earlier.counts
        if np.any(window.counts < 0):
            raise ValueError("LatencyHistogram.Since: 'earlier' is not an earlier copy")
        window.count = self.count - earlier.count
        window.total_s = self.total_s - earlier.total_s
        nonzero = np.flatnonzero(window.counts)
        if nonzero.size:
            window.max_s = min(_UpperEdge(int(nonzero[-1])), self.max_s)
        return window

    def Quantile(self, q: float) -> float:
        """The q-quantile [s], 0 <= q <= 1 (NaN while empty)."""
        if self.count == 0:
            return math.nan
        rank = max(1, math.ceil(q * self.count))
        i = int(np.searchsorted(np.cumsum(self.counts), rank))
        return min(_UpperEdge(i), self.max_s)

    @property
    def mean_s(self) -> float:
        """The mean [s] (NaN while empty)."""
        return self.total_s / self.count if self.count else math.nan

    def Summary(self) -> dict[str, float]:
        """count, mean_s, p50_s, p99_s and max_s."""
        return {"count": self.count, "mean_s": self.mean_s, "p50_s": self.Quantile(0.50),
                "p99_s": self.Quantile(0.99), "max_s": self.max_s}


@contextlib.contextmanager
def FrozenGc() -> Iterator[None]:
    """Collects once, then exempts every object alive from collections until the end.

    Enter it after the set-up (diagrams, simulators, sockets), around the loop
    that must keep its cycle; objects made inside are collected as usual. On
    exit the frozen objects are handed back to the collector, so what the
    loop's set-up leaves behind is freed.
    """
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


class GcPauses:
    """The garbage collector's pauses [s] by generation, recorded from ``gc.callbacks``.

    Call :meth:`Close` when done (it removes the callback).
    """

    def __init__(self):
        self._start = 0.0
        self._pauses: list[tuple[int, float]] = []
        gc.callbacks.append(self._Callback)

    def _Callback(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._start = time.perf_counter()
        else:
            self._pauses.append((info["generation"], time.perf_counter() - self._start))

    def Take(self) -> dict[str, dict]:
        """Per generation ("gen0".."gen2"): count and max_s of the pauses since the last Take."""
        pauses, self._pauses = self._pauses, []
        out = {}
        for g in range(3):
            d = [p for gen, p in pauses if gen == g]
            out[f"gen{g}"] = {"count": len(d), "max_s": max(d) if d else 0.0}
        return out

    def Close(self) -> None:
        """Stops recording."""
        if self._Callback in gc.callbacks:
            gc.callbacks.remove(self._Callback)
