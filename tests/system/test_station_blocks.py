"""Every timed block of the station is marked as the station's (grinding.framework.callback_times).

``grinding-bench`` charges a callback to the station or to the controller by its
class's mark (``@StationBlock``); a station block that declares its callbacks
through ``Timed`` without the mark would be counted as the controller's time.
"""

import ast
import importlib
import inspect
import pkgutil
import sys
import textwrap

from pydrake.systems.framework import LeafSystem

import grinding.cell
from grinding.framework.callback_times import STATION, StationBlock, Timed

# The station's modules: the simulated cell's and the LCM interface's.
STATION_MODULES = (
    *(f"grinding.cell.{m.name}" for m in pkgutil.iter_modules(grinding.cell.__path__)),
    "grinding.diagrams.lcm_station",
    "grinding.diagrams.station",
)


def _CallsTimed(cls: type) -> bool:
    """Whether the class's own source calls ``Timed(`` (a comment or docstring does not count)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    return any(isinstance(node, ast.Call)
               and (getattr(node.func, "id", None) == "Timed"
                    or getattr(node.func, "attr", None) == "Timed")
               for node in ast.walk(tree))


def _TimedLeafSystems(module) -> list[type]:
    """The LeafSystem classes defined in ``module`` whose source calls ``Timed(``."""
    return [cls for cls in vars(module).values()
            if isinstance(cls, type) and issubclass(cls, LeafSystem)
            and cls.__module__ == module.__name__ and _CallsTimed(cls)]


def _Unmarked(classes) -> list[str]:
    """The classes not decorated with ``@StationBlock`` themselves (an inherited mark does not
    count: each timed class says what it is)."""
    return [cls.__qualname__ for cls in classes if cls.__dict__.get("callback_group") != STATION]


def test_every_timed_leaf_system_of_the_station_is_a_station_block():
    timed = {}
    for name in STATION_MODULES:
        for cls in _TimedLeafSystems(importlib.import_module(name)):
            timed[f"{name}.{cls.__qualname__}"] = cls
    # The search finds the station's blocks (a search that finds nothing checks nothing).
    assert {"grinding.cell.process_force.GrindingProcess", "grinding.cell.ft_sensor.WeldWrench",
            "grinding.diagrams.lcm_station.ForceTorqueReceiver"} <= set(timed), sorted(timed)
    unmarked = [key for key, cls in timed.items() if _Unmarked([cls])]
    assert not unmarked, f"timed station blocks without @StationBlock: {unmarked}"


class _TimedBlock(LeafSystem):
    """A block declaring its output through Timed."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("y", 1, Timed(self, self._Calc))

    def _Calc(self, context, out):
        out.SetAtIndex(0, 1.0)


@StationBlock
class _MarkedBlock(_TimedBlock):
    """The same, marked, and calling Timed itself."""

    def __init__(self):
        LeafSystem.__init__(self)
        self.DeclareVectorOutputPort("y", 1, Timed(self, self._Calc))


class _InheritsTheMark(_MarkedBlock):
    """A subclass of a marked block that calls Timed but is not marked itself."""

    def __init__(self):
        LeafSystem.__init__(self)
        self.DeclareVectorOutputPort("z", 1, Timed(self, self._Calc))


class _Untimed(LeafSystem):
    """A block that only mentions Timed( in its docstring."""


def test_the_check_refuses_a_timed_block_without_its_mark():
    assert _CallsTimed(_TimedBlock) and _CallsTimed(_MarkedBlock)
    assert not _CallsTimed(_Untimed)
    assert _Unmarked([_TimedBlock, _MarkedBlock, _InheritsTheMark]) == [
        "_TimedBlock", "_InheritsTheMark"]
    found = _TimedLeafSystems(sys.modules[__name__])
    assert set(found) == {_TimedBlock, _MarkedBlock, _InheritsTheMark}
