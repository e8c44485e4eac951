"""The launcher's terminal: prefixed node lines and the live table."""

from __future__ import annotations

import os
import sys
import threading


class Console:
    """Prefixed node lines and the live table; on a TTY the table stays at the bottom, redrawn in place, and the
    nodes' routine ``[INFO]`` lines (their periodic counts) go to their log files only: warnings, errors and
    anything else a node prints still show. Into a pipe or file every line is written."""

    QUIET = ("[INFO]", "[DEBUG]")

    def __init__(self, stream=None):
        self.stream = stream or sys.stdout
        self.tty = self.stream.isatty()
        self.lock = threading.Lock()
        self.table: list[str] = []
        self.drawn = 0

    def _erase(self) -> None:
        if self.drawn:
            self.stream.write(f"\x1b[{self.drawn}F\x1b[J")
            self.drawn = 0

    def _draw(self) -> None:
        if self.table:
            self.stream.write("\n".join(self.table) + "\n")
            self.drawn = len(self.table)

    def node_line(self, name: str, line: str) -> None:
        if self.tty and line.lstrip().startswith(self.QUIET):
            return  # in logs/<name>.log already (the process group tees it there)
        self.say(f"[{name}] {line}")

    def _lost(self) -> None:
        """The console went away (a pipe whose reader, ``af experiment``, was killed): the graph must still be
        stopped, so what follows goes nowhere; the nodes' logs keep their lines."""
        self.stream, self.tty, self.drawn = open(os.devnull, "w"), False, 0

    def say(self, text: str) -> None:
        with self.lock:
            try:
                if self.tty:
                    self._erase()
                self.stream.write(text + "\n")
                if self.tty:
                    self._draw()
                self.stream.flush()
            except OSError:
                self._lost()

    def show(self, table: list[str], plain: list[str]) -> None:
        """``table`` (header and a row per observer) on a TTY; otherwise ``plain``'s lines that changed."""
        with self.lock:
            try:
                self._show(table, plain)
            except OSError:
                self._lost()

    def _show(self, table: list[str], plain: list[str]) -> None:
        if self.tty:
            self._erase()
            self.table = table
            self._draw()
        else:
            for row in plain:
                if row not in self.table:
                    self.stream.write(f"[live] {row}\n")
            self.table = plain
        self.stream.flush()
