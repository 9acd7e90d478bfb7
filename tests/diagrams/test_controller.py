"""grinding.diagrams.controller: MakeController builds the controller a scenario names, every
one with the smooth controller's ports."""

import re

import pytest

from conftest import quiet_scenario
from grinding.config import ScenarioError
from grinding.control.baselines import CONTROLLER_NAMES
from grinding.diagrams.controller import CONTROLLERS, MakeController


def _ports(diagram):
    return ([(diagram.get_input_port(i).get_name(), diagram.get_input_port(i).size())
             for i in range(diagram.num_input_ports())],
            [(diagram.get_output_port(i).get_name(), diagram.get_output_port(i).size())
             for i in range(diagram.num_output_ports())])


def test_every_controller_exports_the_smooth_controllers_ports():
    s = quiet_scenario(name="Short")
    expected = _ports(MakeController(s))
    assert tuple(CONTROLLERS) == CONTROLLER_NAMES
    for name in CONTROLLER_NAMES:
        assert _ports(MakeController(s, controller=name)) == expected, name
    with pytest.raises(ValueError, match="unknown controller 'pid'.*hard-switch"):
        MakeController(s, controller="pid")


@pytest.mark.parametrize("kwargs, message", [
    ({"controller": "pid"}, "unknown controller 'pid' (known: smooth, "),
    ({"distance": "lidar"}, "distance must be one of"),
    ({"controller": "impedance", "distance": "camera"}, "the smooth controller only"),
    ({"controller": "admittance", "runtime_inputs": True}, "not 'admittance's"),
])
def test_a_controller_the_builder_cannot_make_is_refused_naming_the_value(kwargs, message):
    with pytest.raises(ScenarioError, match=re.escape(message)):
        MakeController(quiet_scenario(name="Short"), **kwargs)
