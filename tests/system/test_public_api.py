"""The public API: five names from ``grinding``, keywords after the first, docstrings that guide.

``from grinding import LoadScenario, MakeStation, MakeController,
BuildClosedLoop, RunScenario`` works; the names load lazily (``import
grinding.control`` does not import the diagram builders); every argument
after the first is a keyword; each docstring says what to call, and in what
order; and the loop written by hand in the documented order is the loop
``RunScenario`` runs.
"""

import inspect
import subprocess
import sys

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

import grinding
from grinding import BuildClosedLoop, LoadScenario, MakeController, MakeStation, RunScenario
from grinding.diagrams.closed_loop import ReadLog
from grinding.diagrams.station import InitializeContext

PUBLIC = ("LoadScenario", "MakeStation", "MakeController", "BuildClosedLoop", "RunScenario")


def test_the_public_names_are_the_five():
    assert tuple(grinding.__all__) == PUBLIC
    assert set(PUBLIC) <= set(dir(grinding))
    with pytest.raises(AttributeError, match="no attribute 'MakeGrindingStation'"):
        grinding.MakeGrindingStation  # noqa: B018 (reached through its subpackage only)


def _Imported(code: str) -> set[str]:
    """The grinding modules a fresh interpreter has imported after ``code``."""
    probe = (code + "; import sys; "
             "print(' '.join(m for m in sys.modules if m.startswith('grinding')))")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    return set(result.stdout.split())


def test_importing_the_control_layer_does_not_import_the_diagrams():
    imported = _Imported("import grinding.control")
    assert "grinding.control" in imported
    assert not any(m.startswith("grinding.diagrams") for m in imported), sorted(imported)
    assert not any(m.startswith("grinding.evaluation") for m in imported), sorted(imported)
    # A public name loads its module when it is used, and only then.
    assert "grinding.diagrams.closed_loop" in _Imported("import grinding; grinding.BuildClosedLoop")


@pytest.mark.parametrize("name", PUBLIC)
def test_arguments_after_the_first_are_keywords(name):
    parameters = list(inspect.signature(getattr(grinding, name)).parameters.values())
    assert parameters[0].kind == inspect.Parameter.POSITIONAL_OR_KEYWORD
    assert all(p.kind == inspect.Parameter.KEYWORD_ONLY for p in parameters[1:]), parameters


# What each docstring must name: what comes before it, and what must follow.
GUIDES = {
    "LoadScenario": ("first", "RunScenario", "MakeStation"),
    "MakeStation": ("LoadScenario", "MakeController", "BuildClosedLoop",
                    "InitializeContext", "true_contact_force_W", "F_normal", "F_filtered"),
    "MakeController": ("MakeStation", "BuildClosedLoop", "InitializeContext",
                       "F_normal", "F_filtered"),
    "BuildClosedLoop": ("Simulator", "InitializeContext", "RunScenario",
                        "true_contact_force_W", "F_normal", "F_filtered"),
    "RunScenario": ("LoadScenario", "BuildClosedLoop", "InitializeContext", "RunMonitor",
                    "scenario.yaml", "replay.html"),
}


@pytest.mark.parametrize("name", PUBLIC)
def test_each_docstring_says_what_to_call_and_in_what_order(name):
    doc = inspect.getdoc(getattr(grinding, name))
    assert doc and len(doc.splitlines()) >= 5, doc
    for word in GUIDES[name]:
        assert word in doc, (name, word)


@pytest.mark.slow
def test_the_hand_written_loop_in_the_documented_order_is_the_run():
    """BuildClosedLoop's docstring loop gives RunScenario's log, sample for sample."""
    scenario = LoadScenario(name="Short", overrides=["camera.enabled=false"])
    end = 0.2
    _, log = RunScenario(scenario, replay=False, figures=False, progress=False,
                         duration_s=end)
    loop = BuildClosedLoop(scenario)
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    InitializeContext(loop.diagram, context, scenario)
    simulator.AdvanceTo(end)
    raw, _ = ReadLog(loop.logger, context, loop.logged)
    np.testing.assert_array_equal(raw["F_normal"].ravel(), log["F_raw"])
    assert np.std(log["F_raw"]) > 0  # the F/T noise is in it: the seeds matter


def test_make_station_and_make_controller_take_keywords():
    scenario = LoadScenario(name="Short", overrides=["camera.enabled=false"])
    station = MakeStation(scenario, faults=())
    controller = MakeController(scenario, controller="impedance")
    assert station.HasOutputPort("true_contact_force_W")
    assert controller.HasOutputPort("F_filtered") and controller.HasOutputPort("F_normal")
    with pytest.raises(TypeError):
        MakeController(scenario, "impedance")  # the controller's name is a keyword
