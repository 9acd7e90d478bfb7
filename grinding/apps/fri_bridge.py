"""grinding-fri-bridge: the bridge between LCM and the KUKA FRI 1.x, next to the KRC.

It listens on ``--host`` (default ``hardware.bridge_host``, 127.0.0.1: this
machine only) and hears the KRC at ``--krc-address`` alone (default
``hardware.krc_address``). ``--check S`` is the commissioning check: no LCM,
every packet of the KRC answered with a hold where the arm is (the hold pose
follows the measurements; zero additive torque) for S seconds, then the
link's statistics; exit 0 if the KRC was heard, 1 if not. ``--help`` gives
the start order on the cell (KRL side included) and the hold at each step.
"""

import dataclasses
import logging
import math
import signal
import sys
import threading

from grinding.apps.common import OneLineParser
from grinding.hardware.fri_bridge import (
    LOG,
    BridgeConfig,
    FriBridgeCore,
    FriBridgeUdp,
    LinkReport,
)
from grinding.hardware.latency import FrozenGc

EPILOG = """start order on the cell (the bridge's hold at each step):
  1. KRL: the FRI configuration names this PC (its address, UDP port hardware.fri_port,
     49938) and the cycle (hardware.fri_cycle_s).
  2. start the bridge (first --check 10: below). It listens; nothing is sent yet.
  3. KRL: friOpen. Monitor mode: the bridge mirrors the KRC's own setpoint, as FRI
     requires, and its hold pose follows the arm.
  4. KRL: move to the start pose (robot.initial_q_deg) in monitor mode: the hold
     pose follows the move.
  5. KRL: joint-impedance control, friStart (command mode). The bridge, still
     waiting, holds where the arm is (the hold stiffness; the pose follows every
     measurement). $FRI_FRM_INT[1] tells KRL its state: 0 waiting, 1 armed, 2 hold.
  6. start the controller (grinding-sim --set hardware.interface=lcm, the same LCM
     URL). The bridge arms at its first fresh command with the link healthy.
  7. the path's end, a fault or a hold request latches the hold: frozen at the last
     measured pose while in command mode; it follows the arm again outside it.
  8. after a hold: remove its cause, SIGUSR1 (re-arm): the bridge waits again and
     arms at the next controller's fresh commands.
  9. KRL: friStop (monitor mode: mirrored again), friClose; then stop the bridge.

examples (next to the KRC at 192.168.0.20, this PC at 192.168.0.100; the controller
runs grinding-sim with the same LCM URL):
  grinding-fri-bridge --host 192.168.0.100 --krc-address 192.168.0.20 --check 10
  grinding-fri-bridge --host 192.168.0.100 --krc-address 192.168.0.20 \\
      --lcm-url "udpm://239.255.76.67:7667?ttl=0"

Only commands that answer a status it published in the last max_missed_cycles
cycles are obeyed (a controller stamps each with that status's utime); a stranger's,
or a second controller's, holds the arm. A multicast TTL above 0 is refused unless
hardware.allow_network_lcm is true. SIGUSR1 re-arms the bridge after a safe hold;
SIGTERM or Ctrl-C stops it.

exit codes:
  0    stopped (SIGTERM or Ctrl-C), or --check heard the KRC
  1    --check: no packet from the KRC
  2    bad input: one line on stderr naming the option or field"""


def _parser() -> OneLineParser:
    p = OneLineParser(prog="grinding-fri-bridge", epilog=EPILOG, description=(
        "Bridge LCM to the KUKA FRI 1.x next to the KRC: answer every FRI packet of the KRC\n"
        "with the controller's latest command, publish the arm's status and F/T wrench on LCM."))
    p.add_argument("--scenario", default=None, metavar="FILE", help="scenario YAML file")
    p.add_argument("--scenario-name", default=None, metavar="NAME",
                   help="which scenario (default: Paper, or the file's only one)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="dotted.path=value", help="override a scenario field (repeatable)")
    p.add_argument("--lcm-url", default=None, metavar="URL",
                   help="LCM URL (default: hardware.lcm_url; must reach the controller)")
    p.add_argument("--host", default=None, metavar="ADDRESS",
                   help="IPv4 address to listen on, the interface facing the KRC (default: "
                   "hardware.bridge_host, 127.0.0.1: this machine only; 0.0.0.0: every "
                   "interface)")
    p.add_argument("--krc-address", default=None, metavar="ADDRESS",
                   help="the KRC's IPv4 address, the only sender heard (default: "
                   "hardware.krc_address, 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, metavar="N",
                   help="UDP port (default: hardware.fri_port)")
    p.add_argument("--log", default=None, metavar="FILE",
                   help="record every LCM message to this LCM log")
    p.add_argument("--check", type=float, default=None, metavar="S",
                   help="commissioning check without LCM: answer the KRC with a hold where "
                   "the arm is (the pose follows the measurements; zero additive torque) for S "
                   "seconds, then print the link's statistics (exit 1 if the KRC was not heard)")
    return p


def main(argv=None) -> int:
    """Entry point of ``grinding-fri-bridge`` (exit 2: bad input)."""
    from grinding.config import ScenarioError

    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    try:
        scenario, port = _CheckedInput(args)
    except ScenarioError as e:
        print(f"grinding-fri-bridge: error: {e}", file=sys.stderr)
        return 2
    from pydrake.lcm import DrakeLcm

    from grinding.hardware.lcm_log import LcmLogRecorder

    h = scenario.hardware
    url = h.lcm_url
    config = BridgeConfig.FromScenario(scenario)
    if args.check is not None:  # nobody commands: hold at once, do not wait
        config = dataclasses.replace(config, command_wait_s=0.0)
        url = "memq://"
    lcm = DrakeLcm(url)
    recorder = LcmLogRecorder(lcm, args.log) if args.log else None
    core = FriBridgeCore(config, lcm)
    try:
        udp = FriBridgeUdp(core, h.bridge_host, port)
    except OSError as e:
        print(f"grinding-fri-bridge: error: cannot listen on {h.bridge_host}:{port}: {e}",
              file=sys.stderr)
        return 2
    _Serve(args, core, udp, config, url, recorder)
    return _Report(args, core, udp, config)


def _CheckedInput(args) -> tuple:
    """The scenario with the options applied, and the UDP port, every option checked.

    Raises:
        ScenarioError: Bad input (the message names the option or field).
    """
    from grinding.config import Ipv4Problem, LoadScenario, ScenarioError, ValidateScenario

    scenario = LoadScenario(args.scenario, name=args.scenario_name, overrides=args.overrides)
    h = scenario.hardware
    for option, value, field, interface in (
            ("--host", args.host, "bridge_host", True),
            ("--krc-address", args.krc_address, "krc_address", False)):
        if value is not None:
            problem = Ipv4Problem(value, interface)
            if problem is not None:
                raise ScenarioError(f"{option}: {problem}")
            setattr(h, field, value.strip())
    if args.lcm_url is not None:  # checked as the scenario's (e.g. its multicast TTL)
        h.lcm_url = args.lcm_url
    ValidateScenario(scenario)
    if args.check is not None and not (math.isfinite(args.check) and args.check > 0):
        raise ScenarioError(f"--check must be a time > 0 [s], got {args.check}")
    url = h.lcm_url
    if args.check is None and url.startswith("memq"):
        raise ScenarioError(f"LCM URL '{url}' stays inside this process; pass --lcm-url "
                            "(e.g. a udpm:// URL the controller uses too)")
    port = args.port if args.port is not None else h.fri_port
    if not 1 <= port <= 65535:
        raise ScenarioError(f"--port must be 1..65535, got {port}")
    return scenario, port


def _Serve(args, core: FriBridgeCore, udp: FriBridgeUdp, config: BridgeConfig, url: str,
           recorder) -> None:
    """Answers the KRC until SIGTERM, Ctrl-C or (``--check``) the check's time; SIGUSR1
    re-arms. Closes the socket and the LCM log."""
    stop = threading.Event()
    signal.signal(signal.SIGUSR1, lambda *_: core.Rearm())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    if args.check is not None:
        timer = threading.Timer(args.check, stop.set)
        timer.daemon = True
        timer.start()
        LOG.info("FRI bridge check on %s:%d for %g s, hearing the KRC at %s only", *udp.address,
                 args.check, config.krc_address)
    else:
        LOG.info("FRI bridge on %s:%d, hearing the KRC at %s only, LCM %s; SIGUSR1 re-arms",
                 *udp.address, config.krc_address, url)
    try:
        with FrozenGc():
            udp.Serve(stop)
    except KeyboardInterrupt:
        pass
    finally:
        udp.Close()
        if recorder is not None:
            recorder.Close()


def _Report(args, core: FriBridgeCore, udp: FriBridgeUdp, config: BridgeConfig) -> int:
    """Prints the link's statistics (``--check``: its report); the exit code (1: ``--check``
    never heard the KRC)."""
    if args.check is not None:
        print(LinkReport(core, udp.address, args.check))
        if core.stats.replies == 0:
            print(f"grinding-fri-bridge: no measurement packet from the KRC at "
                  f"{config.krc_address} reached {udp.address[0]}:{udp.address[1]}",
                  file=sys.stderr)
            return 1
        return 0
    s = core.stats
    print(f"packets {s.packets}, replies {s.replies}, lost {s.lost}, ignored {s.ignored_old}, "
          f"malformed {s.malformed}, strangers dropped {s.strangers}; final state "
          f"{core.state.name}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
