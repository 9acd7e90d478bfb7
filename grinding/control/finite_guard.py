"""A guard for measurements: the last finite value in place of a NaN or an inf.

The controller's laws must never see a NaN: a sensor that returns one for a
tick would poison every filter and integrator after it. :class:`FiniteGuard`
passes its inputs through while every element is finite and holds their last
finite value otherwise, so the laws keep computing from the last good
sample while the safety supervisor, fed the raw measurement, holds the arm
(``grinding.control.safety``). :func:`AllFinite` is the check, on Python
floats (for a few short vectors several times cheaper than numpy's).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem

from grinding.framework.callback_times import Timed
from grinding.framework.selectors import ExportLawWithMemory


def AllFinite(*vectors) -> bool:
    """Whether every element of the vectors is finite."""
    return all(map(math.isfinite, itertools.chain(*vectors)))


class LastFinite(LeafSystem):
    """FiniteGuard's law: y = [u_1, ..., u_n] if every element is finite, else the last y.

    One input port per guarded signal (``inputs``: (name, size) pairs), so
    that no C++ Multiplexer comes before it (a Multiplexer's output depends
    on time, and everything computed from it would be computed again at
    every step). The output is [y, y - initial]: its second half is what the
    guard's memory keeps (a ZeroOrderHold, whose default is zero), fed back
    as ``last`` (so last + initial is the last y, ``initial`` before any).

    The output's prerequisites are the guarded inputs only, not ``last``:
    y depends on ``last`` only while an input is not finite, and then
    ``last`` does not change (it samples y itself, which is ``last``), so
    the cached y is always this calculation's result. Declaring ``last``
    would make the memory's own sample, at each tick, invalidate y and the
    arm's kinematics after it, computed again before the next measurement
    (the wall-force filter reads them at the F/T's rate).

    .. pydrake_system::

        name: LastFinite
        input_ports:
        - <inputs' names>
        - last
        output_ports:
        - y
    """

    def __init__(self, inputs: tuple[tuple[str, int], ...], initial: np.ndarray):
        super().__init__()
        self._u = [self.DeclareVectorInputPort(name, size) for name, size in inputs]
        n = sum(size for _, size in inputs)
        self._initial = np.asarray(initial, float)
        self._last = self.DeclareVectorInputPort("last", n)
        self._n = n
        self.DeclareVectorOutputPort("y", 2 * n, Timed(self, self._calc),
                                     prerequisites_of_calc={u.ticket() for u in self._u})

    def _calc(self, context, output) -> None:
        values = [port.Eval(context) for port in self._u]
        y = output.get_mutable_value()
        n = self._n
        if all(AllFinite(u.tolist()) for u in values):
            start = 0
            for u in values:
                y[start:start + u.size] = u
                start += u.size
            y[n:] = y[:n] - self._initial
        else:
            last = self._last.Eval(context)
            y[n:] = last
            y[:n] = last + self._initial


class FiniteGuard(Diagram):
    """Passes measurements through, or their last finite values when one is not finite.

    Output ``y`` = ``u`` (the inputs, concatenated) if every element is
    finite, else the last finite value (``initial`` before any): the
    controller's laws never see a NaN, the supervisor (fed the raw
    measurement) holds. With several inputs (``inputs``), a tick where any
    is not finite holds them all, as the supervisor's last valid state does
    for q and v (the controller guards them with one: ``GuardMeasurements``).

    One Python callback per change of the inputs (:class:`LastFinite`). The
    last finite value is y itself, sampled at each tick of ``rate_hz`` by a
    C++ ZeroOrderHold and fed back (``ExportLawWithMemory``).

    .. pydrake_system::

        name: FiniteGuard
        input_ports:
        - u (or the names of ``inputs``)
        output_ports:
        - y
    """

    def __init__(self, size: int, rate_hz: float, initial=None,
                 inputs: tuple[tuple[str, int], ...] | None = None):
        """
        Args:
            size: The size of y (the inputs' sizes add up to it).
            rate_hz: The tick rate of the measurements [Hz].
            initial: y before any finite input (default zeros).
            inputs: (name, size) of the input ports (default one, "u").
        """
        super().__init__()
        inputs = (("u", size),) if inputs is None else tuple(inputs)
        if sum(n for _, n in inputs) != size:
            raise ValueError(f"the inputs' sizes add up to {sum(n for _, n in inputs)}, "
                             f"not {size}")
        initial = np.zeros(size) if initial is None else np.asarray(initial, float)
        if initial.shape != (size,) or not np.all(np.isfinite(initial)):
            raise ValueError(f"initial must be {size} finite values")
        builder = DiagramBuilder()
        leaf = builder.AddNamedSystem("last_finite", LastFinite(inputs, initial))
        ExportLawWithMemory(builder, leaf, (("y", size), ("from_initial", size)),
                            1.0 / rate_hz, memory="from_initial")
        builder.BuildInto(self)
