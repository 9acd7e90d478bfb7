"""grinding.diagrams.closed_loop: the station and the controller wired into one diagram."""

import pytest

from conftest import quiet_scenario
from grinding.diagrams.closed_loop import RUNTIME_INPUTS, BuildClosedLoop
from grinding.diagrams.controller import MakeController


def test_the_closed_loop_exports_the_runtime_inputs_only_when_asked():
    s = quiet_scenario(name="Short")
    assert BuildClosedLoop(s).diagram.num_input_ports() == 0
    loop = BuildClosedLoop(s, runtime_inputs=True)
    assert [loop.diagram.get_input_port(i).get_name()
            for i in range(loop.diagram.num_input_ports())] == list(RUNTIME_INPUTS)
    with pytest.raises(ValueError, match="smooth controller"):
        MakeController(s, controller="impedance", runtime_inputs=True)
