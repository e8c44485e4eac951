"""Child processes of a graph: start them with their own logs, stop them in reverse order, by PID.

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

    ``stop()`` sends SIGINT to each process that still runs, waits up to ``grace`` seconds, then sends
    SIGTERM and finally SIGKILL, always to the PID it started (each child leads its own session, so a
    terminal's Ctrl-C reaches the children only through this group, in order).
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
        """Stop every process, newest first; returns the exit code of each by name."""
        codes = {}
        for process in reversed(self.processes):
            codes[process.name] = stop_process(process.popen, self.grace)
            if process.reader is not None:
                process.reader.join(timeout=self.grace)
        return codes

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


def stop_process(popen: subprocess.Popen, grace: float) -> int:
    """SIGINT, then SIGTERM, then SIGKILL to ``popen.pid``, each after ``grace`` seconds; returns the exit code."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if popen.poll() is not None:
            break
        try:
            popen.send_signal(sig)
        except ProcessLookupError:
            break
        try:
            popen.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            continue
    return popen.wait()


def wait_until(predicate, timeout: float, interval: float = 0.05) -> bool:
    """Poll ``predicate`` until it is true or ``timeout`` seconds pass; returns its last value."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value or time.monotonic() > deadline:
            return bool(value)
        time.sleep(interval)
