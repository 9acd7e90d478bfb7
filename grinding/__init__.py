"""Hybrid position/force control with a compliant wrist for wall grinding, on Drake.

An implementation of K. Mohy El Dine et al., "Hybrid Position/Force Control
with Compliant Wrist for Grinding", MUGV 2018. The public API, in the order a
script calls it::

    from grinding import LoadScenario, RunScenario

    scenario = LoadScenario(name="Short", overrides=["task.force_N=60"])
    metrics, log = RunScenario(scenario, out_dir="runs/short")

``LoadScenario`` comes first (every other name takes its scenario);
``RunScenario`` does the rest. Wiring the diagram by hand instead:
``MakeStation`` and ``MakeController`` build the two halves,
``BuildClosedLoop`` connects them port by port (and logs), then a
``Simulator`` on its diagram, and on the simulator's root context, before
simulating, one ``grinding.diagrams.station.InitializeContext`` (every noise
source seeded from ``scenario.seed`` by one ``SetRandomContext``, and the
locked joint: ``BuildClosedLoop``'s docstring shows the loop, and
``examples/closed_loop.py`` runs it). All arguments after the
first are keywords. Everything else is reached through its subpackage:
``grinding.config`` (the scenario), ``grinding.model`` (the plant models),
``grinding.control`` (the paper's blocks), ``grinding.perception`` (the
camera distance), ``grinding.cell`` (the simulated cell),
``grinding.hardware`` (FRI and LCM), ``grinding.diagrams`` (the builders),
``grinding.evaluation`` (metrics, figures, bench) and ``grinding.apps`` (the
console scripts).

The names are imported lazily (PEP 562), so ``import grinding.control``
does not load the diagram builders.
"""

__version__ = "0.2.0"

_PUBLIC = {
    "LoadScenario": "grinding.config",
    "MakeStation": "grinding.diagrams.station",
    "MakeController": "grinding.diagrams.controller",
    "BuildClosedLoop": "grinding.diagrams.closed_loop",
    "RunScenario": "grinding.evaluation.run",
}
__all__ = list(_PUBLIC)


def __getattr__(name: str):
    if name in _PUBLIC:
        import importlib

        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'grinding' has no attribute '{name}'")


def __dir__():
    return sorted([*globals(), *__all__])
