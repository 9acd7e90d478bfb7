"""Grinding live in Meshcat: sliders for the force target and the path speed, a Stop button.

What it shows: the closed loop in real time in a browser
(``BuildClosedLoop(scenario, meshcat=..., runtime_inputs=True)``): Drake's
``MeshcatVisualizer`` draws the cell, and its ``ContactVisualizer`` draws the
disc-wall contact force as an arrow (400 N per metre; the station adds both
when given a Meshcat). Two sliders in Meshcat's control panel drive the
controller's optional runtime inputs (``runtime_inputs=True``):

- "force target [N]" -> ``F_final``: ForceLoop's F_final^d (Eq. 13) and the
  matched reference; moved while grinding, it steps the target (the
  supervisor's force limits stay the scenario's: 1.5 x ``task.force_N``, so
  the slider stops at 1.25 x);
- "path speed [x]" -> ``speed_scale``: the path's clock rate (0: the path
  stops, 1: as planned; ramped over the trajectory's 0.2 s hold ramp). The
  run still ends at ``--duration`` (default: the planned path plus
  ``settle_time_s``): a slowed path needs a longer one to be finished.

Unconnected, both inputs are the scenario's values; here a small source
system, ``MeshcatSliders``, samples the sliders at 50 Hz into its discrete
state (the values hold between samples, as a real operator panel's would)
and feeds them in. The "Stop" button ends the run at the next step. Every
``--every`` seconds the console shows the time, the slider values and the
true contact force.

Meshcat serves on localhost only (open the printed URL in a browser on this
machine). After the run the view stays open until Ctrl-C or another click
on Stop (``--exit``: quit at once).

Run::

    .venv/bin/python examples/meshcat_live.py [--duration S] [--no-realtime] [--exit]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass

from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem

from grinding import BuildClosedLoop, LoadScenario
from grinding.diagrams.closed_loop import RunMonitor
from grinding.diagrams.meshcat_view import LocalMeshcat
from grinding.diagrams.station import InitializeContext
from grinding.model.cell_model import RealWallPose

FORCE_SLIDER = "force target [N]"
SPEED_SLIDER = "path speed [x]"
STOP_BUTTON = "Stop"


class MeshcatSliders(LeafSystem):
    """Meshcat sliders as output ports: each sampled at ``rate_hz`` into discrete state.

    Args:
        meshcat: The Meshcat whose sliders are read.
        sliders: (port name, slider name, min, max, step, initial value) per
            slider; the slider is added, the port outputs its value (1).
        rate_hz: How often the sliders are read [Hz].
    """

    def __init__(self, meshcat: Meshcat, sliders, rate_hz: float = 50.0):
        super().__init__()
        self._meshcat = meshcat
        self._groups = []
        for port, name, low, high, step, value in sliders:
            meshcat.AddSlider(name, low, high, step, value)
            group = self.DeclareDiscreteState([value])
            self.DeclareStateOutputPort(port, group)
            self._groups.append((group, name))
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate_hz, 0.0, self._Read)
        self.DeclareInitializationDiscreteUpdateEvent(self._Read)

    def _Read(self, context, discrete_state) -> None:
        for group, name in self._groups:
            discrete_state.set_value(group, [self._meshcat.GetSliderValue(name)])


@dataclass
class LiveRun:
    """What a live run did: when it ended, whether Stop ended it, the sliders' last values."""

    end_s: float
    stopped: bool
    force_target_N: float
    speed_scale: float


def Run(args, meshcat: Meshcat) -> LiveRun:
    """Builds the live loop on ``meshcat`` and runs it to ``args.duration`` or Stop."""
    scenario = LoadScenario(name=args.scenario_name)
    F = scenario.task.force_N
    loop = BuildClosedLoop(scenario, meshcat=meshcat, runtime_inputs=True)
    builder = DiagramBuilder()
    closed = builder.AddNamedSystem("closed_loop", loop.diagram)
    sliders = builder.AddNamedSystem("sliders", MeshcatSliders(meshcat, (
        ("F_final", FORCE_SLIDER, 0.25 * F, 1.25 * F, 1.0, F),
        ("speed_scale", SPEED_SLIDER, 0.0, 1.5, 0.05, 1.0))))
    for name in ("F_final", "speed_scale"):
        builder.Connect(sliders.GetOutputPort(name), closed.GetInputPort(name))
    meshcat.AddButton(STOP_BUTTON)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    InitializeContext(loop.diagram, root, scenario)
    end = loop.path.duration + scenario.settle_time_s if args.duration is None else args.duration
    monitor = RunMonitor(loop.controller, root, scenario, end, progress=False)
    station = loop.station.GetMyContextFromRoot(root)
    slider_context = sliders.GetMyContextFromRoot(root)
    n_W = RealWallPose(scenario).rotation().matrix()[:, 2]
    clicks = meshcat.GetButtonClicks(STOP_BUTTON)
    next_print = [0.0]
    stopped = [False]

    def Monitor(context) -> EventStatus:
        t = context.get_time()
        if t >= next_print[0]:
            next_print[0] = t + args.every
            force = sliders.GetOutputPort("F_final").Eval(slider_context)[0]
            speed = sliders.GetOutputPort("speed_scale").Eval(slider_context)[0]
            contact = 0.0 + loop.station.GetOutputPort("true_contact_force_W").Eval(
                station) @ n_W
            print(f"t {t:6.2f} s  target {force:5.1f} N  speed x{speed:4.2f}  "
                  f"contact {contact:6.2f} N", flush=True)
        if meshcat.GetButtonClicks(STOP_BUTTON) > clicks:
            stopped[0] = True
            return EventStatus.ReachedTermination(None, "the Stop button")
        return monitor(context)

    simulator.set_monitor(Monitor)
    simulator.set_target_realtime_rate(1.0 if args.realtime else 0.0)
    simulator.Initialize()
    simulator.AdvanceTo(end)
    t = root.get_time()
    print(f"{'stopped by the Stop button' if stopped[0] else 'ended'} at {t:.2f} s "
          f"of {end:.2f} s", flush=True)
    return LiveRun(t, stopped[0], sliders.GetOutputPort("F_final").Eval(slider_context)[0],
                   sliders.GetOutputPort("speed_scale").Eval(slider_context)[0])


def Parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario-name", default="Short")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated time [s] (default: the path plus settle_time_s)")
    parser.add_argument("--every", type=float, default=1.0, help="print period [s]")
    parser.add_argument("--no-realtime", dest="realtime", action="store_false",
                        help="simulate as fast as possible")
    parser.add_argument("--exit", action="store_true",
                        help="quit when the run ends (default: keep serving until Ctrl-C)")
    return parser


def main(argv=None) -> int:
    args = Parser().parse_args(argv)
    meshcat = LocalMeshcat()
    print(f"Meshcat: {meshcat.web_url()} (open it in a browser on this machine)", flush=True)
    Run(args, meshcat)
    if not args.exit:
        print("the view stays open: Ctrl-C (or Stop) to quit", flush=True)
        clicks = meshcat.GetButtonClicks(STOP_BUTTON)
        try:
            while meshcat.GetButtonClicks(STOP_BUTTON) == clicks:
                time.sleep(0.1)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
