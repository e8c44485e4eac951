"""Benchmark (not a test): wall time of ``af --help`` and of every ``af COMMAND --help``.

Each help is run --runs times (default 5) as a fresh process, as a user's shell runs it; the table shows the
median, the fastest and the slowest run per command, the median CPU time (user + system) of the process,
which a busy machine inflates far less than the wall time, and whether the output was the help text alone
(stdout the usage and nothing else, stderr empty: no library banner). With --json the last line is one JSON
object with the same figures. The af it runs is this interpreter's: PYTHONPATH pointing at another checkout's
src/af_* packages times that code instead (how the before figures in docs/development.md were taken).

Run: .venv/bin/python bench/bench_cli.py [--runs 5] [--commands 'af,af trial'] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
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
    """Wall and CPU seconds of ``runs`` runs of ``af COMMAND --help``, and whether it printed the help alone."""
    seconds, cpu, clean = [], [], True
    for _ in range(runs):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        done = subprocess.run([str(AF), *command, "--help"], capture_output=True, text=True, check=False)
        seconds.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
        if done.returncode != 0:
            raise SystemExit(f"af {' '.join(command)} --help exited {done.returncode}: {done.stderr.strip()}")
        clean = clean and done.stdout.startswith("usage: ") and not done.stderr
    return {
        "median_s": statistics.median(seconds),
        "min_s": min(seconds),
        "max_s": max(seconds),
        "cpu_median_s": statistics.median(cpu),
        "clean": clean,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=5, help="runs per command (default 5)")
    parser.add_argument("--json", action="store_true", help="also print the figures as one JSON object, last")
    parser.add_argument("--commands", help="comma-separated subset, e.g. 'af,af trial' (default: every command)")
    args = parser.parse_args()
    if args.runs < 1:
        parser.error(f"--runs must be at least 1, got {args.runs}")
    figures = {}
    print(f"af COMMAND --help, {args.runs} runs each, wall time of a fresh process ({AF})")
    print(f"{'command':24s} {'median s':>9s} {'min s':>7s} {'max s':>7s} {'cpu s':>7s}  output")
    chosen = commands()
    if args.commands:
        wanted = {name.strip() for name in args.commands.split(",")}
        chosen = [c for c in chosen if " ".join(("af", *c)) in wanted]
        if not chosen:
            parser.error(f"--commands {args.commands!r} names no command (e.g. 'af,af trial')")
    for command in chosen:
        name = " ".join(("af", *command))
        row = figures[name] = time_help(command, args.runs)
        stdout = "help only" if row["clean"] else "OTHER OUTPUT"
        times = f"{row['median_s']:9.3f} {row['min_s']:7.3f} {row['max_s']:7.3f} {row['cpu_median_s']:7.3f}"
        print(f"{name:24s} {times}  {stdout}", flush=True)
    slowest = max(figures, key=lambda name: figures[name]["median_s"])
    print(f"slowest median: {slowest} {figures[slowest]['median_s']:.3f} s wall, load average {os.getloadavg()[0]:.1f}")
    if args.json:
        print(json.dumps({"runs": args.runs, "commands": figures, "slowest": slowest, "load": os.getloadavg()[0]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
