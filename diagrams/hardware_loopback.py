"""The hardware chain, end to end, without hardware: ``HardwareLoopback``.

controller (LCM station) -> LCM -> ``grinding-fri-bridge`` core -> FRI 1.x UDP
on 127.0.0.1 -> simulated KRC (the simulated cell) -> and back.

Threads and clocks. One process: the simulated KRC runs in the calling
thread; the bridge's UDP loop in a second thread; the controller runs inside
the bridge's LCM wait (both share one in-process bus, ``hardware.lcm_url``,
memq by default), so each status is answered by the command computed from
it. The KRC steps in lockstep with the answers (``grinding.hardware.simulated_krc``)
and is the bridge's clock for packet gaps, so the run is deterministic and
independent of the machine's speed; its wall time shows what the chain
costs. The controller's monitor reports the progress and ends the run (the
path's end, or the safety stop after a trip), and the KRC stops with it.
``grinding.evaluation.hardware_runs.RunHardwareLoopback`` runs it and
writes its outputs.

The bridge listens on 127.0.0.1 and hears the KRC at 127.0.0.1 only
(``hardware.bridge_host`` and ``hardware.krc_address`` are set so in the
copy of the scenario that is run). ``inject`` (e.g. a ``LinkImpairment``)
acts on the KRC's packets before they leave.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import threading
import time
from collections.abc import Callable

from pydrake.geometry import Meshcat
from pydrake.lcm import DrakeLcm

from grinding.config import Scenario, ValidateScenario
from grinding.diagrams.closed_loop import LOGGED
from grinding.diagrams.lcm_loop import LcmControllerLoop
from grinding.diagrams.station import InitializeContext, MakeGrindingStation
from grinding.hardware.fri_bridge import BridgeConfig, FriBridgeCore, FriBridgeUdp
from grinding.hardware.simulated_krc import SimulatedKrc

# The ground truth the KRC's cell logs (the station's rows of LOGGED).
KRC_LOGGED = tuple((port, size) for system, port, size in LOGGED if system == "station")


class HardwareLoopback:
    """The controller, the bridge and a simulated KRC, wired on one in-process bus.

    Args:
        scenario: A validated scenario; it is run with ``hardware.interface:
            lcm`` (a copy is changed, validated again).
        meshcat: For the simulated cell's visualizers.
        duration_s: Controller time to command for (default the path plus
            ``settle_time_s``).
        controller: The controller diagram's name.
        inject: The simulated KRC's hook on each packet it sends
            (``SimulatedKrc``).
        spool_dir: If given, the KRC's and the controller's logs go to files
            there as the run goes (bounded memory for long runs).
        progress: Print the controller's progress on stderr (its monitor's).

    Attributes:
        scenario: The scenario as run (interface lcm).
        lcm: The bus shared by the controller and the bridge.
        runner: The status-clocked controller (``LcmControllerLoop``).
        core, udp: The bridge's core and its UDP endpoint on 127.0.0.1.
        krc: The simulated KRC (logs ``KRC_LOGGED``).

    Raises:
        ScenarioError: If the scenario's timing does not suit the LCM
            interface (e.g. the control period is no multiple of the FRI cycle).
    """

    def __init__(self, scenario: Scenario, meshcat: Meshcat | None = None,
                 duration_s: float | None = None, controller: str = "smooth",
                 inject: Callable | None = None, spool_dir: str | os.PathLike | None = None,
                 progress: bool = False):
        scenario = copy.deepcopy(scenario)
        scenario.hardware.interface = "lcm"
        scenario.hardware.bridge_host = scenario.hardware.krc_address = "127.0.0.1"
        ValidateScenario(scenario)
        self.scenario = scenario
        self.lcm = DrakeLcm(scenario.hardware.lcm_url)
        self.runner = LcmControllerLoop(scenario, self.lcm, duration_s, controller,
                                        spool_dir=spool_dir, progress=progress)
        # The bridge's clock is the KRC's simulated time; in one process with the
        # controller it never waits for a command (the answer comes while the bus
        # is handled, or not at all).
        config = dataclasses.replace(BridgeConfig.FromScenario(scenario), command_wait_s=0.0)
        self.core = FriBridgeCore(config, self.lcm, clock=lambda: self.krc.time_s)
        self.udp = FriBridgeUdp(self.core, scenario.hardware.bridge_host, 0,
                                silence_timeout_s=1.0)
        self.krc = SimulatedKrc(
            scenario, self.udp.address, MakeGrindingStation(scenario, meshcat),
            lambda station, context: InitializeContext(station, context, scenario),
            logged=KRC_LOGGED, inject=inject, host=scenario.hardware.krc_address,
            spool_dir=spool_dir)
        self.bridge_error: str | None = None

    def Run(self, on_cycle: Callable[[int], None] | None = None) -> tuple[str | None, float]:
        """Runs the chain to the controller's end; returns (failure, wall time [s]).

        ``on_cycle`` is called with each FRI cycle's index once the cycle is
        over (in the KRC's thread; the bridge and the controller are idle).

        The KRC stops when the controller does (its end, or its safety stop)
        or the bridge's thread fails. The failure is the first of: the
        simulation diverging, the bridge's thread failing, the controller's,
        the KRC's, the bridge's hold reason (None if none). The sockets are
        closed afterwards.
        """
        stop = self.runner.finished

        def serve() -> None:
            try:
                self.udp.Serve(stop)
            except Exception as e:  # noqa: BLE001 (reported as the run's failure)
                self.bridge_error = f"bridge: {type(e).__name__}: {e}"
                stop.set()

        thread = threading.Thread(target=serve, name="fri-bridge", daemon=True)
        wall_start = time.perf_counter()
        thread.start()
        failure = None
        try:
            self.krc.Run(self.runner.end_s, stop=stop, on_cycle=on_cycle)
        except RuntimeError as e:  # a diverging simulation: keep what was logged
            failure = str(e).splitlines()[0]
        finally:
            wall = time.perf_counter() - wall_start
            stop.set()
            thread.join(timeout=5.0)
            self.udp.Close()
            self.krc.Close()
        return (failure or self.bridge_error or self.runner.failure or self.krc.failure
                or self.core.hold_reason), wall
