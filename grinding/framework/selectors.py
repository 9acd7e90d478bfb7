"""Drake's C++ blocks around the Python ones: named slices of a vector, and memories.

A LeafSystem that computes several vectors together (a cache entry) and
declares each as its own Python output port pays a Python callback per
port per evaluation (about 7 us each with pydrake). Computing them as one
output and handing out the slices with a Selector (C++; its outputs depend
on its input only, unlike Demultiplexer's, which depend on time too and are
recomputed at every event; it copies, where a MatrixGain would multiply an
inf into NaN) costs one callback in all (:func:`AddSelectors`). The same
holds for joining vectors: Drake's Multiplexer (and Adder) outputs depend on
time, so a Python block fed by one is computed again at every step;
:func:`AddConcatenation` joins them with a Selector.

A block whose output answers the tick's inputs at once (no added period)
and that must also remember something for the next tick would need a
second callback per tick, a discrete update, beside its output. Instead its
output carries what it must remember, and a C++ memory samples it at each
tick and feeds it back as an input (:func:`AddMemory`): the output at tick k
depends on the inputs at k and on the output at k - 1, with one Python
callback per tick.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import LinearSystem, Selector, SelectorParams, ZeroOrderHold


def AddSelectors(builder: DiagramBuilder, source: OutputPort,
                 layout: tuple[tuple[str, int], ...], prefix: str = "",
                 name: str | None = None) -> dict[str, OutputPort]:
    """One Drake Selector on ``source`` with an output per (name, size) of ``layout``.

    The Selector copies the elements (C++; its outputs depend on its input
    only), so an infinite element stays infinite, which a MatrixGain would
    turn into NaN (0 x inf) in the other rows.

    Args:
        builder: The builder of the diagram holding ``source``'s system.
        source: A vector output port of size sum(sizes).
        layout: (name, size) of consecutive slices of ``source``.
        prefix: Prepended to the output port names (and the system's name).
        name: The Selector's system name (default: ``prefix`` + the source
            port's name + "_slices").

    Returns:
        name -> the output port of that slice.

    Raises:
        ValueError: The sizes do not add up to the source's size.
    """
    total = sum(size for _, size in layout)
    if total != source.size():
        raise ValueError(f"the layout's sizes add up to {total}, the port "
                         f"'{source.get_name()}' has {source.size()}")
    params = SelectorParams()
    params.inputs = [SelectorParams.InputPortParams(name="u", size=total)]
    outputs, start = [], 0
    for slice_name, size in layout:
        outputs.append(SelectorParams.OutputPortParams(
            name=prefix + slice_name, selections=[
                SelectorParams.OutputSelection(input_port_index=0, input_offset=start + i)
                for i in range(size)]))
        start += size
    params.outputs = outputs
    selector = builder.AddNamedSystem(
        name or f"{prefix}{source.get_name()}_slices", Selector(params))
    builder.Connect(source, selector.get_input_port())
    return {slice_name: selector.GetOutputPort(prefix + slice_name)
            for slice_name, _ in layout}


def AddConcatenation(builder: DiagramBuilder, sources: list[OutputPort], name: str
                     ) -> OutputPort:
    """The vector [sources[0]; sources[1]; ...] by one Drake Selector.

    Drake's Multiplexer does the same, but its output depends on time (so
    everything computed from it is computed again at every step, even when
    its inputs have not changed); a Selector's depends on its inputs only.
    """
    params = SelectorParams()
    params.inputs = [SelectorParams.InputPortParams(name=f"u{i}", size=port.size())
                     for i, port in enumerate(sources)]
    params.outputs = [SelectorParams.OutputPortParams(name="y", selections=[
        SelectorParams.OutputSelection(input_port_index=i, input_offset=j)
        for i, port in enumerate(sources) for j in range(port.size())])]
    selector = builder.AddNamedSystem(name, Selector(params))
    for i, port in enumerate(sources):
        builder.Connect(port, selector.get_input_port(i))
    return selector.get_output_port()


def AddJoin(builder: DiagramBuilder, layout: tuple[tuple[str, int], ...], name: str):
    """A Drake Selector joining named inputs into one vector, for a Python block to read once.

    A Python block that reads n input ports pays n Evals per callback (about
    a microsecond each with pydrake, more with cold caches); fed by one
    join, it reads one. The Selector's outputs depend on its inputs only.

    Args:
        builder: The builder of the diagram.
        layout: (name, size) of the inputs, in the order of the joined vector.
        name: The Selector's system name.

    Returns:
        (the Selector, whose input ports bear ``layout``'s names, to export;
        its output port "y", of size sum(sizes)).
    """
    params = SelectorParams()
    params.inputs = [SelectorParams.InputPortParams(name=port, size=size)
                     for port, size in layout]
    params.outputs = [SelectorParams.OutputPortParams(name="y", selections=[
        SelectorParams.OutputSelection(input_port_index=i, input_offset=j)
        for i, (_, size) in enumerate(layout) for j in range(size)])]
    selector = builder.AddNamedSystem(name, Selector(params))
    return selector, selector.get_output_port()


def AddMemory(builder: DiagramBuilder, source: OutputPort, period_s: float, name: str,
              initial=None) -> OutputPort:
    """A C++ memory of ``source``: its value at the last tick of period ``period_s``.

    The memory samples ``source`` at t_k = k period_s (offset 0) and outputs
    that sample over (t_k, t_k+1]; at t_k itself (before the tick's updates)
    it still outputs the sample of t_k-1, or ``initial`` before the first
    tick. It is a ZeroOrderHold when ``initial`` is zero (or None), else a
    discrete LinearSystem x' = u, y = x whose default state is ``initial``;
    a LinearSystem multiplies by its matrices, so its input must then stay
    finite (an inf would turn into NaN).

    Args:
        builder: The builder holding ``source``'s system.
        source: A vector output port.
        period_s: The sampling period [s].
        name: The memory's system name.
        initial: Its value before the first sample (size of ``source``).

    Returns:
        The memory's output port (connect it back to the block's input).
    """
    n = source.size()
    x0 = np.zeros(n) if initial is None else np.asarray(initial, float)
    if x0.shape != (n,):
        raise ValueError(f"memory '{name}': initial has shape {x0.shape}, expected ({n},)")
    if not np.any(x0):
        memory = builder.AddNamedSystem(name, ZeroOrderHold(period_s, n))
    else:
        if not np.all(np.isfinite(x0)):
            raise ValueError(f"memory '{name}': initial must be finite")
        memory = builder.AddNamedSystem(name, LinearSystem(
            np.zeros((n, n)), np.eye(n), np.eye(n), np.zeros((n, n)), period_s))
        memory.configure_default_state(x0)
    builder.Connect(source, memory.get_input_port())
    return memory.get_output_port()


def ExportLawWithMemory(builder: DiagramBuilder, law,
                        layout: tuple[tuple[str, int], ...] | None, period_s: float,
                        memory: str = "memory", initial=None) -> dict[str, OutputPort]:
    """Wires a block's law and its memory, and exports the block's ports.

    ``law`` is a LeafSystem whose input ``last`` takes what it must remember
    back as of the previous tick (:func:`AddMemory` at ``period_s``, named
    "last", ``initial`` before the first tick). What it remembers is either

    - one slice of its output: its output ``y`` is ``layout``'s slices, one of
      them (``memory``) what it must remember, handed out by a Selector
      (:func:`AddSelectors`); or
    - its whole output (``layout`` None): ``law`` has one output port, which
      is at once what it remembers and an output of the diagram, under its
      own name (no Selector; ``memory`` is not used).

    Every other input of ``law`` and every other slice (or the one output)
    become the ports of the diagram being built, with their names, inputs in
    ``law``'s order, then outputs.

    Returns:
        name -> the exported output's port inside ``builder`` (to connect it
        to other blocks of the diagram too).
    """
    if layout is None:
        if law.num_output_ports() != 1:
            raise ValueError(f"law '{law.get_name()}': layout None needs one output port, "
                             f"it has {law.num_output_ports()}")
        remembered = law.get_output_port()
        ports = {remembered.get_name(): remembered}
    else:
        ports = AddSelectors(builder, law.GetOutputPort("y"), layout)
        remembered = ports.pop(memory)
    builder.Connect(AddMemory(builder, remembered, period_s, "last", initial),
                    law.GetInputPort("last"))
    for i in range(law.num_input_ports()):
        port = law.get_input_port(i)
        if port.get_name() != "last":
            builder.ExportInput(port, port.get_name())
    for name, port in ports.items():
        builder.ExportOutput(port, name)
    return ports
