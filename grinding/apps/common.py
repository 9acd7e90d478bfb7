"""What the console scripts share: one-line argument errors, plain help, the files a run wrote."""

import argparse
import contextlib
import sys
import time
from pathlib import Path

# The order in which a run's files are listed (FIGURES: the fig*.png); others
# follow, sorted.
FIGURES = "fig*.png"
OUTPUT_ORDER = ("scenario.yaml", "metrics.json", "log.npz", FIGURES, "replay.html", "lcm.log",
                "camera_calibration.yaml")

class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (exit 2), without the usage.

    Its ``description`` and ``epilog`` are printed as written (line breaks kept).
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def NewRunFolder(prefix: str = "") -> Path:
    """``runs/PREFIX<date>-<time>`` under the working directory: a script's default ``--out``.

    Held with ``fresh`` (:func:`HoldFolder`): made then, with ``-2``, ``-3``,
    ... appended if a script started in the same second took the name.
    """
    return Path("runs") / f"{prefix}{time.strftime('%Y%m%d-%H%M%S')}"


def HoldFolder(prog: str, hold: contextlib.ExitStack, path: Path, outputs, *,
               existing: str = "refuse", option: str = "--out", fresh: bool = False):
    """Holds ``path`` for the script until ``hold`` closes; None after printing why it cannot.

    The one line (``PROG: error: ...``) is grinding.config.outputs.RunFolder's
    refusal: a folder that cannot be made or written, that another run holds,
    or that holds the script's earlier outputs (``outputs``) and ``existing``
    is "refuse". ``fresh``: a new folder (:func:`NewRunFolder`'s).

    Returns:
        The grinding.config.outputs.RunFolder (its ``path``), or None.
    """
    from grinding.config.outputs import OutputFolderError, RunFolder

    try:
        return hold.enter_context(RunFolder(path, outputs, existing=existing, option=option,
                                            fresh=fresh))
    except OutputFolderError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return None


def FileTimes(folder: Path) -> dict[str, int]:
    """The files directly in ``folder`` and their modification times [ns]; {} if none."""
    folder = Path(folder)
    if not folder.is_dir():
        return {}
    return {p.name: p.stat().st_mtime_ns for p in folder.iterdir() if p.is_file()}


def WrittenSince(folder: Path, before: dict[str, int]) -> list[str]:
    """The files of ``folder`` made or changed since ``before`` (:func:`FileTimes`)."""
    return [name for name, t in FileTimes(folder).items() if before.get(name) != t]


def DescribeFiles(names: list[str]) -> str:
    """The names in a run's order, the figures (``fig*.png``) as one range with their count."""
    names = set(names)
    figures = sorted(n for n in names if Path(n).match(FIGURES))
    listed = []
    for entry in OUTPUT_ORDER:
        if entry == FIGURES and figures:
            listed.append(figures[0] if len(figures) == 1
                          else f"{figures[0]} .. {figures[-1]} ({len(figures)} figures)")
        elif entry in names:
            listed.append(entry)
    listed += sorted(names - set(OUTPUT_ORDER) - set(figures))
    return ", ".join(listed) if listed else "nothing"
