"""How long the README's Quick start takes on a fresh clone: the numbers the README quotes.

Clones the repository's HEAD into a temporary folder (or takes ``--checkout``),
runs each command of the README's Quick start there exactly as written (the
first installs and runs the main job, the second installs the test extra and
runs the whole suite), then the fast subset (``python -m pytest -m "not slow"``)
in the same venv, and writes each command's wall time, exit code and last
output line into quick_start.json and quick_start.md:

    .venv/bin/python benchmarks/quick_start_times.py          # about 30 min on 2 cores
    .venv/bin/python benchmarks/quick_start_times.py --smoke  # a few seconds, into /tmp

Run it on an idle machine: the times are the machine's (its CPU count and
load average are recorded beside them). ``--smoke`` times two trivial
commands in this checkout into a temporary folder, so the script cannot rot
(tests/system/test_benchmarks.py runs it).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
FAST = '.venv/bin/python -m pytest -m "not slow"'


def QuickStartCommands(text: str) -> list[str]:
    """The shell commands of a README's Quick start section, one per line (``\\`` joined)."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines)
                 if re.match(r"^#+\s+.*quick start", line, re.I))
    level = len(lines[start]) - len(lines[start].lstrip("#"))
    commands, in_code, buffer = [], False, ""
    for line in lines[start + 1:]:
        heading = re.match(r"^(#+)\s", line)
        if heading and not in_code and len(heading.group(1)) <= level:
            break
        if line.strip().startswith("```"):
            in_code = not in_code
            continue
        stripped = line.strip().removeprefix("$ ")
        if not in_code or not stripped or stripped.startswith("#"):
            continue
        if stripped.endswith("\\"):
            buffer += stripped[:-1] + " "
            continue
        commands.append(buffer + stripped)
        buffer = ""
    return commands


def Timed(command: str, cwd: Path, log: Path) -> dict:
    """Runs ``command`` in bash in ``cwd``, its output into ``log``; its time, code, last line."""
    start = time.monotonic()
    with log.open("w") as out:
        code = subprocess.call(["bash", "-c", command], cwd=cwd, stdout=out,
                               stderr=subprocess.STDOUT)
    wall = time.monotonic() - start
    lines = [line for line in log.read_text(errors="replace").splitlines() if line.strip()]
    return {"command": command, "wall_time_s": round(wall, 1), "exit_code": code,
            "last_line": lines[-1] if lines else ""}


def Render(results: dict) -> str:
    """quick_start.md's text."""
    def Load(key: str) -> str:
        return "unknown" if results.get(key) is None else f"{results[key][0]:.2f}"

    out = ["# The Quick start's times", "",
           f"Measured {results['date']} on {results['machine']['cpus']} CPUs (load average "
           f"{Load('load_average_before')} before, {Load('load_average_after')} after), in a "
           f"fresh clone of {results['commit']}; regenerate with `{results['regenerate']}`."
           + (f" {results['note']}." if results.get("note") else ""), "",
           "| command | wall time | exit code | its last line |", "|---|---|---|---|"]
    for r in results["commands"]:
        out.append(f"| `{r['command']}` | {r['wall_time_s'] / 60:.1f} min | {r['exit_code']} "
                   f"| {r['last_line'].replace('|', '/')} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkout", type=Path, default=None,
                   help="an existing checkout to run in (default: a fresh clone of HEAD)")
    p.add_argument("--out", type=Path, default=HERE, metavar="DIR",
                   help="where quick_start.json and .md go (default: benchmarks/)")
    p.add_argument("--smoke", action="store_true",
                   help="two trivial commands in this checkout, into a temporary folder")
    args = p.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from grinding.config.outputs import WriteText

    scratch = Path(tempfile.mkdtemp(prefix="quick-start-"))
    if args.smoke:
        checkout, out = ROOT, scratch
        commands = [f"{sys.executable} -c 'import grinding'",
                    f"{sys.executable} -m pytest --collect-only -q tests/system/test_readme.py"]
    else:
        checkout, out = args.checkout, args.out
        if checkout is None:
            checkout = scratch / "grinding"
            subprocess.check_call(["git", "clone", "-q", str(ROOT), str(checkout)])
        commands = [*QuickStartCommands((checkout / "README.md").read_text()), FAST]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=checkout,
                            capture_output=True, text=True).stdout.strip()
    before = os.getloadavg()
    timed = []
    for i, command in enumerate(commands):
        timed.append(Timed(command, checkout, scratch / f"command-{i}.log"))
        print(f"{timed[-1]['wall_time_s']:8.1f} s  exit {timed[-1]['exit_code']}  {command}",
              flush=True)
    results = {"date": time.strftime("%Y-%m-%d"), "commit": commit,
               "machine": {"cpus": os.cpu_count()}, "load_average_before": before,
               "load_average_after": os.getloadavg(), "commands": timed,
               "regenerate": ".venv/bin/python benchmarks/quick_start_times.py"}
    out.mkdir(parents=True, exist_ok=True)
    WriteText(out / "quick_start.json", json.dumps(results, indent=1) + "\n")
    WriteText(out / "quick_start.md", Render(results))
    print(f"wrote {out / 'quick_start.md'} and {out / 'quick_start.json'} (logs in {scratch})")
    return 0 if all(r["exit_code"] == 0 for r in timed) else 1


if __name__ == "__main__":
    sys.exit(main())
