"""grinding.framework: a law wired with its memory, and the tick clock."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from grinding.framework.selectors import ExportLawWithMemory
from grinding.framework.tick_time import TickTime


class _Accumulate(LeafSystem):
    """y = last + u (its whole output is what it remembers)."""

    def __init__(self, outputs=1):
        super().__init__()
        self._u = self.DeclareVectorInputPort("u", 2)
        self._last = self.DeclareVectorInputPort("last", 2)
        for i in range(outputs):
            self.DeclareVectorOutputPort(
                f"y{i}", 2, lambda c, out: out.SetFromVector(
                    self._last.Eval(c) + self._u.Eval(c)))


def test_whole_output_memory_starts_at_initial_and_adds_a_tick_each_period():
    builder = DiagramBuilder()
    law = builder.AddNamedSystem("law", _Accumulate())
    ports = ExportLawWithMemory(builder, law, None, 0.1, initial=[1.0, 2.0])
    assert list(ports) == ["y0"]
    dut = builder.Build()
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == ["u"]
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    dut.GetInputPort("u").FixValue(context, [0.5, -1.0])
    y = dut.GetOutputPort("y0")
    np.testing.assert_array_equal(y.Eval(context), [1.5, 1.0])  # initial + u
    simulator.AdvanceTo(0.25)  # the samples of 0 and 0.1 and 0.2: three ticks
    np.testing.assert_allclose(y.Eval(context), [1.0 + 4 * 0.5, 2.0 - 4 * 1.0])


def test_whole_output_memory_needs_one_output_port():
    builder = DiagramBuilder()
    law = builder.AddNamedSystem("law", _Accumulate(outputs=2))
    with pytest.raises(ValueError, match="one output port"):
        ExportLawWithMemory(builder, law, None, 0.1)


@pytest.mark.parametrize("t, expected", [(0.0, 0.0), (0.002, 0.002), (0.0039, 0.002),
                                         (0.004 - 1e-12, 0.004), (1.0001, 1.0)])
def test_tick_time_is_the_last_tick_at_or_before_t(t, expected):
    assert TickTime(t, 500.0) == pytest.approx(expected, abs=1e-12)
