"""A run's folder, read back: its log.npz and metrics.json printed, plotted, the figures redrawn.

What it shows: every run (``grinding-sim --out DIR``, ``RunScenario(...,
out_dir=DIR)``) writes its log as ``log.npz``, one numpy array per key
(``grinding/evaluation/figures.py`` documents the keys: ``t``, ``F_d``,
``F_filtered``, ``F_raw``, ``F_contact``, ``p``, ``r_d``, ``S_f``, ...), and
its metrics as ``metrics.json``. This script loads them with numpy and json
alone (no simulation), prints the run's summary and the force around the
touch-down, plots the normal force (``--plot FILE``: the contact force, the
raw and filtered F/T force and F_d against time, PNG) and, with
``--figures DIR``, redraws the paper's Figures 3-11 and the removal map
(Fig. 12) from the log (``grinding.evaluation.figures.MakeFigures``).

Make a run folder first, e.g.::

    .venv/bin/grinding-sim --scenario-name Short --out runs/short

Run::

    .venv/bin/python examples/replay_log.py runs/short [--plot force.png] [--figures DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def Summary(log: dict, metrics: dict) -> list[str]:
    """The lines printed for a run: its metrics, then the force around the first contact."""
    t = log["t"]
    lines = [f"{t.size} samples, t = {t[0]:.3f} .. {t[-1]:.3f} s; completed: "
             f"{metrics.get('completed')} ({metrics.get('failure') or 'the path was run'})"]
    for key in ("first_contact_time_s", "impact_time_s", "contact_force_max_N",
                "impact_overshoot_N", "force_error_rms_N", "path_error_rms_mm",
                "safety_stop"):
        value = metrics.get(key)
        if value is not None:
            lines.append(f"  {key}: {value:.3f}" if isinstance(value, float)
                         else f"  {key}: {value}")
    touch = np.flatnonzero(log["F_contact"] > 1.0)
    if touch.size == 0:
        lines.append("no contact in the log (the contact force never exceeded 1 N)")
        return lines
    lines.append(f"{'t_s':>7} {'contact_N':>10} {'F_raw_N':>8} {'F_filtered_N':>13} "
                 f"{'F_d_N':>7}")
    first = touch[0]
    step = max(1, int(round(0.1 / np.median(np.diff(t))))) if t.size > 1 else 1
    for i in range(max(0, first - 2 * step), min(t.size, first + 10 * step), step):
        lines.append(f"{t[i]:7.3f} {log['F_contact'][i]:10.2f} {log['F_raw'][i]:8.2f} "
                     f"{log['F_filtered'][i]:13.2f} {log['F_d'][i]:7.2f}")
    return lines


def PlotForce(log: dict, path: Path) -> None:
    """The normal force against time, as a PNG (matplotlib's object API, no pyplot)."""
    fig = Figure(figsize=(8, 4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    t = log["t"]
    ax.plot(t, log["F_raw"], color="0.75", lw=0.6, label="F/T, raw")
    ax.plot(t, log["F_contact"], lw=1.0, label="contact (truth)")
    ax.plot(t, log["F_filtered"], lw=1.2, label="F/T, filtered (Eq. 7)")
    ax.plot(t, log["F_d"], "k--", lw=1.0, label="F_d (Eq. 13)")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("normal force [N]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path, help="a run's folder (log.npz, metrics.json)")
    parser.add_argument("--plot", type=Path, default=None, help="write the force plot (PNG)")
    parser.add_argument("--figures", type=Path, default=None,
                        help="redraw the figures into this folder (3-11, the paper's; 12, the "
                             "removal map)")
    args = parser.parse_args(argv)

    log_path = args.run_dir / "log.npz"
    if not log_path.is_file():
        print(f"replay_log.py: no log.npz in {args.run_dir}", file=sys.stderr)
        return 2
    with np.load(log_path, allow_pickle=False) as data:
        log = {key: data[key] for key in data.files}
    metrics_path = args.run_dir / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.is_file() else {}
    # metrics.json is strict JSON: NaN and inf were written as null.
    metrics = {k: (math.nan if v is None and k.endswith(("_s", "_N", "_mm")) else v)
               for k, v in metrics.items()}
    for line in Summary(log, metrics):
        print(line)
    if args.plot is not None:
        PlotForce(log, args.plot)
        print(f"wrote {args.plot}")
    if args.figures is not None:
        from grinding.evaluation.figures import MakeFigures

        paths = MakeFigures(log, metrics, args.figures)
        print(f"wrote {len(paths)} figures into {args.figures}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
