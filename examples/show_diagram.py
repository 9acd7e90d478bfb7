"""The closed loop's block diagram as an SVG (Drake's graphviz, drawn by ``dot``).

What it shows: every Drake diagram describes itself in graphviz
(``GetGraphvizString``): its systems, their named ports and the connections.
This script builds the closed loop (``BuildClosedLoop``: the station, the
controller, the logger), or one of its halves (``--system controller``: the
paper's Figure 2 as blocks; ``--system station``: the simulated cell), and
writes the graph as SVG with graphviz's ``dot -Tsvg``. ``--depth`` is how
many levels of nested diagrams are drawn open (1: the closed loop's
subsystems as boxes with their ports; larger: the blocks inside them).
``--distance camera`` measures D_wall from the ArUco marker in the camera's
image, as the paper does (the default, ``geometric``, from the kinematics).
``docs/architecture.svg`` is this script's output::

    .venv/bin/python examples/show_diagram.py --system controller --distance camera \
        --out docs/architecture.svg

Without graphviz installed (``sudo apt-get install -y graphviz``), it writes the
``.dot`` file next to where the SVG would go, says so, and exits 0; any
graphviz viewer (or https://dreampuf.github.io/GraphvizOnline) draws it.

Run::

    .venv/bin/python examples/show_diagram.py [--system closed_loop|controller|station]
        [--distance geometric|camera] [--depth 1] [--out closed_loop.svg]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

from grinding import BuildClosedLoop, LoadScenario

SYSTEMS = ("closed_loop", "controller", "station")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario-name", default="Short")
    parser.add_argument("--system", choices=SYSTEMS, default="closed_loop")
    parser.add_argument("--depth", type=int, default=1,
                        help="levels of nested diagrams drawn open (default 1)")
    parser.add_argument("--distance", choices=("geometric", "camera"), default="geometric",
                        help="the source of D_wall (camera: the ArUco marker, as the paper)")
    parser.add_argument("--out", type=Path, default=None,
                        help="the SVG to write, its folder made if missing (default: SYSTEM.svg)")
    args = parser.parse_args(argv)
    out = args.out if args.out is not None else Path(f"{args.system}.svg")

    loop = BuildClosedLoop(LoadScenario(name=args.scenario_name), distance=args.distance)
    system = {"closed_loop": loop.diagram, "controller": loop.controller,
              "station": loop.station}[args.system]
    dot_text = system.GetGraphvizString(max_depth=args.depth)
    out.parent.mkdir(parents=True, exist_ok=True)
    dot = shutil.which("dot")
    if dot is None:
        dot_path = out.with_suffix(".dot")
        dot_path.write_text(dot_text)
        print(f"graphviz's dot is not installed: wrote {dot_path} instead of {out} "
              "(sudo apt-get install -y graphviz, then run this again)")
        return 0
    svg = subprocess.run([dot, "-Tsvg"], input=dot_text, capture_output=True, text=True,
                         check=True).stdout
    out.write_text(svg)
    print(f"wrote {out} ({system.get_name()}, depth {args.depth})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
