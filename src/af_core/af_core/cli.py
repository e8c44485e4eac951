# PYTHON_ARGCOMPLETE_OK (shell completion: docs/development.md)
"""The ``af`` command line.

Subcommands are plug-ins: every package of the project registers modules in the ``af.commands`` entry-point
group, and each module provides ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``; its
docstring is the command's description, plain text with examples. A command module imports only the standard
library and argparse-level helpers (``af_core.arguments``) at module level and in ``add_arguments``; its heavy
imports (numpy, torch, pybullet, rclpy) happen in ``run``, so that ``af X --help`` and shell completion need
none of them. This keeps ``af_core`` free of dependencies on the science packages (which depend on it).

Exit codes: 0 success, 1 a run that failed, 2 bad input (one line naming it), 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points
from types import ModuleType

from af_core import lifeline
from af_core.ros_env import DomainLockError

GROUP = "af.commands"


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit code 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, ``af X: error: MESSAGE (see 'af X --help')``, exit 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def load_commands() -> dict[str, ModuleType]:
    """The registered subcommands by name, sorted."""
    return {ep.name: ep.load() for ep in sorted(entry_points(group=GROUP), key=lambda ep: ep.name)}


def build_parser(commands: dict[str, ModuleType]) -> argparse.ArgumentParser:
    """The ``af`` parser with every command's arguments (shell completion needs them all)."""
    parser = Parser(
        prog="af",
        description="Action-Frame mirror system: simulate, perceive, record, train, evaluate and run the graph.",
        epilog="'af COMMAND --help' explains each command, with examples. Exit codes: 0 success, 1 a run that "
        "failed, 2 bad input.",
    )
    subparsers = parser.add_subparsers(
        dest="command", metavar="COMMAND", required=True, parser_class=Parser, help="the command to run"
    )
    for name, module in commands.items():
        sub = subparsers.add_parser(
            name,
            help=module.HELP,
            description=module.__doc__ or module.HELP,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(sub)
        sub.set_defaults(_run=module.run, _parser=sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    lifeline.hold()  # started by af experiment or a test: stop when it is gone
    parser = build_parser(load_commands())
    if "_ARGCOMPLETE" in os.environ:  # the shell asks for completions (docs/development.md): answer and exit
        import argcomplete

        argcomplete.autocomplete(parser)
    try:
        args, unknown = parser.parse_known_args(argv)
        if unknown:  # named by the command's parser, whose help lists what it takes
            args._parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    except SystemExit as done:  # --help (0) or a usage error (2), already printed
        return int(done.code or 0)
    try:
        return int(args._run(args) or 0)
    except UsageError as error:
        one_line = " ".join(str(error).split())  # a message quoting a parser's (YAML, JSON) stays one line
        print(f"af {args.command}: error: {one_line}", file=sys.stderr)
        return 2
    except DomainLockError as error:
        # A planted or foreign lock in the shared temporary directory (docs/reliability.md): worth a look, said
        # in one line without a traceback.
        print(f"af {args.command}: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"af {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our output went away (``af bag info BAG | head``): not an error of the command.
        # Point stdout at /dev/null so the interpreter's final flush does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as error:
        if error.filename is None:
            raise
        # A file the command could not read or write (a full disk, a directory without permission): its name and
        # the reason, without a traceback; what the command finished before stays (af_core.files).
        print(f"af {args.command}: error: {error.filename}: {error.strerror}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
