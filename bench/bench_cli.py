"""Benchmark (not a test): wall time of ``af --help`` and of every ``af COMMAND --help``.

Each help is run --runs times (default 5) as a fresh process, as a user's shell runs it; the table shows the
median, the fastest and the slowest run per command, and whether stdout held nothing but the help text (no
banner of a library before it). With --json the last line is one JSON object with the same figures.

Run: .venv/bin/python bench/bench_cli.py [--runs 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from importlib.metadata import entry_points
from pathlib import Path

AF = Path(sys.prefix) / "bin" / "af"
NESTED = {"bag": ("info", "repair")}
"""Commands with actions of their own, whose helps are timed too."""


def commands() -> list[tuple[str, ...]]:
    """``()`` for ``af --help``, then every registered command (and its actions), sorted."""
    names = sorted(ep.name for ep in entry_points(group="af.commands"))
    listed: list[tuple[str, ...]] = [()]
    for name in names:
        listed.append((name,))
        listed += [(name, action) for action in NESTED.get(name, ())]
    return listed


def time_help(command: tuple[str, ...], runs: int) -> dict:
    """Seconds of each of ``runs`` runs of ``af COMMAND --help``, and whether stdout began with the usage."""
    seconds, clean = [], True
    for _ in range(runs):
        start = time.perf_counter()
        done = subprocess.run([str(AF), *command, "--help"], capture_output=True, text=True, check=False)
        seconds.append(time.perf_counter() - start)
        if done.returncode != 0:
            raise SystemExit(f"af {' '.join(command)} --help exited {done.returncode}: {done.stderr.strip()}")
        clean = clean and done.stdout.startswith("usage: ")
    return {"median_s": statistics.median(seconds), "min_s": min(seconds), "max_s": max(seconds), "clean": clean}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=5, help="runs per command (default 5)")
    parser.add_argument("--json", action="store_true", help="also print the figures as one JSON object, last")
    args = parser.parse_args()
    if args.runs < 1:
        parser.error(f"--runs must be at least 1, got {args.runs}")
    figures = {}
    print(f"af COMMAND --help, {args.runs} runs each, wall time of a fresh process ({AF})")
    print(f"{'command':24s} {'median s':>9s} {'min s':>7s} {'max s':>7s}  stdout")
    for command in commands():
        name = " ".join(("af", *command))
        row = figures[name] = time_help(command, args.runs)
        stdout = "help only" if row["clean"] else "OTHER OUTPUT BEFORE THE HELP"
        print(f"{name:24s} {row['median_s']:9.3f} {row['min_s']:7.3f} {row['max_s']:7.3f}  {stdout}", flush=True)
    slowest = max(figures, key=lambda name: figures[name]["median_s"])
    print(f"slowest median: {slowest} {figures[slowest]['median_s']:.3f} s")
    if args.json:
        print(json.dumps({"runs": args.runs, "commands": figures, "slowest": slowest}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
