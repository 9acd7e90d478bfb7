"""A long run's signal log on disk: a ``VectorLogSink`` emptied into a file as it goes.

A run on the arm logs about 0.5 KB per control tick (the LCM side's signals;
the simulated KRC's ground truth as much again): 1 GB an hour at 500 Hz,
held in memory by Drake's ``VectorLog`` until the run ends. ``SignalSpool``
moves the samples to a file every ``period_s`` of logged time and clears
the sink, so the process keeps at most one period in memory; the file holds
the whole log (raw little-endian float64, per sample its time then the
logged vector), and remains on disk if the run is cut short.

Each spool is drained by the thread that advances its simulator (a Drake
Context is not shared between threads).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from pydrake.systems.framework import Context
from pydrake.systems.primitives import VectorLogSink

# Logged time between drains [s]: short, so that each drain is small (50 rows at
# 500 Hz take about 0.03 ms to write, 500 rows 0.5 ms: in the controller's loop a
# drain delays the next status's tick, and one of 0.5 ms makes a stale answer).
SPOOL_PERIOD_S = 0.1


class SignalSpool:
    """Spools one ``VectorLogSink``'s log to a file.

    Args:
        logger: The sink.
        path: The file; overwritten.
        period_s: Logged time between drains [s] (see :meth:`MaybeDrain`).

    Attributes:
        samples: Samples written to the file so far.
    """

    def __init__(self, logger: VectorLogSink, path: str | os.PathLike,
                 period_s: float = SPOOL_PERIOD_S):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._logger = logger
        self._width = 1 + logger.get_input_port().size()
        self._period = period_s
        self._next = period_s
        self._file = open(self.path, "wb")  # noqa: SIM115 (closed by Close)
        self.samples = 0

    def MaybeDrain(self, context: Context) -> None:
        """Drains once the context's time has passed the next period's end."""
        if context.get_time() >= self._next:
            self.Drain(context)
            self._next = context.get_time() + self._period

    def Drain(self, context: Context) -> None:
        """Appends the samples logged since the last drain to the file; clears the sink."""
        log = self._logger.FindMutableLog(context)
        if log.num_samples() == 0:
            return
        block = np.vstack([log.sample_times()[np.newaxis, :], log.data()]).T
        self._file.write(np.ascontiguousarray(block, "<f8").tobytes())
        self.samples += block.shape[0]
        log.Clear()

    def Load(self, mmap: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(data, sample times) of everything drained: data is (size, N) as
        ``VectorLog.data()``; with ``mmap`` both are read-only views of the file
        (nothing is loaded until sliced)."""
        self._file.flush()
        if self.samples == 0:
            return np.zeros((self._width - 1, 0)), np.zeros(0)
        if mmap:
            block = np.memmap(self.path, "<f8", "r", shape=(self.samples, self._width))
        else:
            block = np.fromfile(self.path, "<f8", count=self.samples * self._width)
            block = block.reshape(self.samples, self._width)
        return block[:, 1:].T, block[:, 0]

    def Close(self, delete: bool = False) -> None:
        """Closes the file (and deletes it if asked)."""
        if not self._file.closed:
            self._file.close()
        if delete:
            self.path.unlink(missing_ok=True)
