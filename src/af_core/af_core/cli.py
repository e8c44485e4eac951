"""The ``af`` command line.

Subcommands are plug-ins: every package of the project registers modules in the ``af.commands`` entry-point
group, and each module provides ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
This keeps ``af_core`` free of dependencies on the science packages (which depend on it).

Exit codes: 0 success, 1 a run that failed, 2 bad input (the message names it).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points
from types import ModuleType

from af_core import lifeline

GROUP = "af.commands"


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit code 2."""


def load_commands() -> dict[str, ModuleType]:
    """The registered subcommands by name, sorted."""
    return {ep.name: ep.load() for ep in sorted(entry_points(group=GROUP), key=lambda ep: ep.name)}


def build_parser(commands: dict[str, ModuleType], selected: str | None = None) -> argparse.ArgumentParser:
    """The ``af`` parser. Only the ``selected`` command's arguments are added (all when ``None``): a
    command's ``add_arguments`` may import heavy modules (pybullet, torch) that other commands never need."""
    parser = argparse.ArgumentParser(
        prog="af",
        description="Action-Frame mirror system: simulate, perceive, record, train, evaluate and run the graph.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module in commands.items():
        sub = subparsers.add_parser(
            name,
            help=module.HELP,
            description=module.__doc__ or module.HELP,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        if selected in (None, name):
            module.add_arguments(sub)
        sub.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    lifeline.hold()  # started by af experiment or a test: stop when it is gone
    commands = load_commands()
    selected = next((arg for arg in argv if not arg.startswith("-")), None)
    args = build_parser(commands, selected if selected in commands else "").parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except UsageError as error:
        print(f"af {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"af {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our output went away (``af bag info BAG | head``): not an error of the command.
        # Point stdout at /dev/null so the interpreter's final flush does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
