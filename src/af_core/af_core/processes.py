"""Child processes of a graph: start them with their own logs, stop them newest first, by PID.

Shared by ``af`` commands that start nodes, by the launcher and by the tests, so that every place that
starts a node also stops it, even on failure: use :class:`ProcessGroup` as a context manager.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class ManagedProcess:
    """One started process; ``log_path`` receives its stdout and stderr."""

    name: str
    argv: list[str]
    log_path: Path
    popen: subprocess.Popen = field(repr=False)
    reader: threading.Thread | None = field(default=None, repr=False)
    env: dict[str, str] | None = field(default=None, repr=False)
    echo: Callable[[str, str], None] | None = field(default=None, repr=False)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def running(self) -> bool:
        return self.popen.poll() is None

    def log_tail(self, lines: int = 20) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except FileNotFoundError:
            return ""


class ProcessGroup:
    """Processes started together and stopped together, newest first.

    ``stop()`` sends SIGINT to each process that still runs, newest first, waits up to ``grace`` seconds for
    all of them together, then sends SIGTERM and finally SIGKILL to those left, always to the PID it started
    (each child leads its own session, so a terminal's Ctrl-C reaches the children only through this group).
    """

    def __init__(self, log_dir: str | os.PathLike, env: Mapping[str, str] | None = None, grace: float = 5.0):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ if env is None else env)
        self.grace = grace
        self.processes: list[ManagedProcess] = []

    def start(
        self,
        name: str,
        argv: Sequence[str],
        env: Mapping[str, str] | None = None,
        echo: Callable[[str, str], None] | None = None,
    ) -> ManagedProcess:
        """Start ``argv`` as ``name``, its output in ``log_dir/<name>.log``.

        With ``echo``, a reader thread tees every output line to the log file and to ``echo(name, line)``
        (the launcher prints it with a ``[name]`` prefix); without it the process writes straight to the file.
        """
        process = self._spawn(name, list(argv), dict(env or {}), echo, "wb")
        self.processes.append(process)
        return process

    def restart(self, process: ManagedProcess) -> ManagedProcess:
        """Start ``process`` again (after it ended) in its place of the start order; its log is appended to."""
        stop_process(process.popen, self.grace)
        if process.reader is not None:
            process.reader.join(timeout=self.grace)
        fresh = self._spawn(process.name, process.argv, process.env or {}, process.echo, "ab")
        self.processes[self.processes.index(process)] = fresh
        return fresh

    def _spawn(self, name, argv, env, echo, mode) -> ManagedProcess:
        log_path = self.log_dir / f"{name}.log"
        handle = open(log_path, mode)
        try:
            popen = subprocess.Popen(
                argv,
                stdout=subprocess.PIPE if echo else handle,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env={**self.env, **env},
                start_new_session=True,
            )
        except BaseException:
            handle.close()
            raise
        reader = None
        if echo:
            reader = threading.Thread(target=_tee, args=(popen.stdout, handle, name, echo), daemon=True)
            reader.start()
        else:
            handle.close()
        return ManagedProcess(name, argv, log_path, popen, reader, env, echo)

    def stop(self) -> dict[str, int]:
        """Stop every process, newest first (:func:`stop_processes`); returns the exit code of each by name."""
        newest_first = list(reversed(self.processes))
        codes = stop_processes([process.popen for process in newest_first], self.grace)
        for process in newest_first:
            if process.reader is not None:
                process.reader.join(timeout=self.grace)
        return {process.name: code for process, code in zip(newest_first, codes, strict=True)}

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc_info) -> None:
        self.stop()


def _tee(stream, handle, name: str, echo: Callable[[str, str], None]) -> None:
    """Copy ``stream`` line by line to ``handle`` (flushed at once) and to ``echo``, until the process ends."""
    with stream, handle:
        for raw in iter(stream.readline, b""):
            handle.write(raw)
            handle.flush()
            try:
                echo(name, raw.decode(errors="replace").rstrip("\n"))
            except Exception:  # a broken console must not stop the log
                pass


def stop_processes(popens: Sequence[subprocess.Popen], grace: float) -> list[int]:
    """SIGINT, then SIGTERM, then SIGKILL to each PID still running, in the given order; each signal goes to all
    of them before waiting up to ``grace`` seconds for them together (one by one, the nodes of a twelve-observer
    graph took 22 s to stop). Returns the exit codes in the same order."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        running = [popen for popen in popens if popen.poll() is None]
        if not running:
            break
        for popen in running:
            try:
                popen.send_signal(sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + grace
        for popen in running:
            try:
                popen.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                continue
    return [popen.wait() for popen in popens]


def stop_process(popen: subprocess.Popen, grace: float) -> int:
    """:func:`stop_processes` of one process; returns its exit code."""
    return stop_processes([popen], grace)[0]


def wait_until(predicate, timeout: float, interval: float = 0.05) -> bool:
    """Poll ``predicate`` until it is true or ``timeout`` seconds pass; returns its last value."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value or time.monotonic() > deadline:
            return bool(value)
        time.sleep(interval)
