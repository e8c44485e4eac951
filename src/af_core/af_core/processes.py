"""Child processes of a graph: start them with their own logs, supervise them, stop them in reverse order, by PID.

Shared by ``af`` commands that start nodes, by the launcher and by the tests, so that every place that
starts a node also stops it, even on failure: use :class:`ProcessGroup` as a context manager. Every child gets a
lifeline (``af_core.lifeline``): it stops itself when this process is gone, and beats. What the group does when
a child ends or stops beating is a setting of that child, its :class:`Policy`.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from af_core.lifeline import Lifeline


@dataclass(frozen=True)
class Policy:
    """What :meth:`ProcessGroup.supervise` does with one process (its settings, as ros2 launch's ``respawn``)."""

    respawn: int = 0
    """Times the process is started again after it ended or hung; past that the group should stop."""
    heartbeat_timeout_s: float = 0.0
    """Seconds without a heartbeat after which the process counts as hung and is killed; 0: not watched."""
    first_heartbeat_s: float = 0.0
    """Seconds from its start within which the first heartbeat must come (model loading, imports); 0: no limit."""
    done_on_success: bool = False
    """Exit code 0 means the group's work is done (the sim's finished schedule), not a failure."""


@dataclass(frozen=True)
class Ended:
    """One process that ended or hung, as :meth:`ProcessGroup.supervise` found and handled it."""

    process: ManagedProcess
    reason: str
    """``exit code 1``, ``killed by SIGKILL`` or ``hung: no heartbeat for 5.0 s (killed with SIGKILL)``."""
    done: bool
    """It ended with 0 and its policy says that is the work done."""
    restarted: ManagedProcess | None
    """The fresh process started in its place, or None: the policy allows no (further) restart."""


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
    policy: Policy = field(default_factory=Policy)
    lifeline: Lifeline | None = field(default=None, repr=False)
    started_at: float = field(default_factory=time.monotonic)
    restarts: int = 0

    @property
    def pid(self) -> int:
        return self.popen.pid

    def running(self) -> bool:
        return self.popen.poll() is None

    def hung(self, now: float) -> float | None:
        """Seconds since the last heartbeat (or since the start, before the first) when that is past the policy's
        timeout; None while it beats in time or is not watched."""
        policy = self.policy
        if self.lifeline is None or not policy.heartbeat_timeout_s:
            return None
        last = self.lifeline.read_beats()
        if last is None:
            if policy.first_heartbeat_s and now - self.started_at > policy.first_heartbeat_s:
                return now - self.started_at
            return None
        return now - last if now - last > policy.heartbeat_timeout_s else None

    def log_tail(self, lines: int = 20) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except FileNotFoundError:
            return ""


STOP_AT_ONCE = 2 * (os.cpu_count() or 1)
"""Processes a group stops at the same time. Not all at once: forty ROS 2 processes leaving DDS together on two
loaded cores took longer than their grace, and were killed; one after another, a 39-node graph took 72 s."""


class ProcessGroup:
    """Processes started together and stopped together, newest first.

    ``stop()`` sends SIGINT to each process that still runs, ``stop_at_once`` at a time, waits up to ``grace``
    seconds for each, then sends SIGTERM and finally SIGKILL, always to the PID it started (each child leads its
    own session, so a terminal's Ctrl-C reaches the children only through this group, in order).
    """

    def __init__(self, log_dir: str | os.PathLike, env: Mapping[str, str] | None = None, grace: float = 5.0):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ if env is None else env)
        self.grace = grace
        self.stop_at_once = STOP_AT_ONCE
        self.processes: list[ManagedProcess] = []
        self._reported: set[int] = set()  # PIDs supervise() has handled

    def start(
        self,
        name: str,
        argv: Sequence[str],
        env: Mapping[str, str] | None = None,
        echo: Callable[[str, str], None] | None = None,
        policy: Policy | None = None,
    ) -> ManagedProcess:
        """Start ``argv`` as ``name``, its output in ``log_dir/<name>.log``, supervised by ``policy``.

        With ``echo``, a reader thread tees every output line to the log file and to ``echo(name, line)``
        (the launcher prints it with a ``[name]`` prefix); without it the process writes straight to the file.
        """
        process = self._spawn(name, list(argv), dict(env or {}), echo, "wb", policy or Policy())
        self.processes.append(process)
        return process

    def restart(self, process: ManagedProcess) -> ManagedProcess:
        """Start ``process`` again (after it ended) in its place of the start order; its log is appended to."""
        self._finish(process)
        fresh = self._spawn(process.name, process.argv, process.env or {}, process.echo, "ab", process.policy)
        fresh.restarts = process.restarts + 1
        self.processes[self.processes.index(process)] = fresh
        return fresh

    def supervise(self) -> list[Ended]:
        """Handle every process that ended or stopped beating since the last call, each by its policy: a hung one
        is killed (SIGKILL: a hung process answers no polite signal), then either is started again or reported
        for the caller to stop the group. Call it from the loop that watches the group."""
        found = []
        now = time.monotonic()
        for process in list(self.processes):
            reason = None
            if process.pid in self._reported:
                continue
            if process.running():
                silent = process.hung(now)
                if silent is None:
                    continue
                process.popen.kill()
                process.popen.wait()
                reason = f"hung: no heartbeat for {silent:.1f} s (killed with SIGKILL)"
            code = process.popen.returncode
            if process.reader is not None:
                process.reader.join(timeout=2.0)  # its last lines, for the caller to show
            self._reported.add(process.pid)
            done = reason is None and code == 0 and process.policy.done_on_success
            restarted = None
            if not done and process.restarts < process.policy.respawn:
                restarted = self.restart(process)
            found.append(Ended(process, reason or exit_reason(code), done, restarted))
        return found

    def _spawn(self, name, argv, env, echo, mode, policy: Policy) -> ManagedProcess:
        log_path = self.log_dir / f"{name}.log"
        handle = open(log_path, mode)
        lifeline = Lifeline(self.grace)
        try:
            popen = subprocess.Popen(
                argv,
                stdout=subprocess.PIPE if echo else handle,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env={**self.env, **env, **lifeline.env},
                start_new_session=True,
                pass_fds=lifeline.pass_fds,
            )
        except BaseException:
            handle.close()
            lifeline.close()
            raise
        lifeline.started()
        reader = None
        if echo:
            reader = threading.Thread(target=_tee, args=(popen.stdout, handle, name, echo), daemon=True)
            reader.start()
        else:
            handle.close()
        return ManagedProcess(name, argv, log_path, popen, reader, env, echo, policy, lifeline)

    def _finish(self, process: ManagedProcess) -> int:
        return self._finish_all([process])[0]

    def _finish_all(self, processes: Sequence[ManagedProcess]) -> list[int]:
        codes = stop_processes([process.popen for process in processes], self.grace, self.stop_at_once)
        for process in processes:
            if process.reader is not None:
                process.reader.join(timeout=self.grace)
            if process.lifeline is not None:
                process.lifeline.close()  # after the process ended: closing it earlier would tell it to stop
        return codes

    def stop(self) -> dict[str, int]:
        """Stop every process, newest first, ``stop_at_once`` at a time; returns the exit code of each by name."""
        newest_first = list(reversed(self.processes))
        return dict(zip((p.name for p in newest_first), self._finish_all(newest_first), strict=True))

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


def stop_processes(popens: Sequence[subprocess.Popen], grace: float, at_once: int = STOP_AT_ONCE) -> list[int]:
    """Stop ``popens``, ``at_once`` of them at a time in their order: each gets SIGINT, then SIGTERM after ``grace``
    seconds, then SIGKILL after ``grace`` more, as if it were stopped alone; returns their exit codes in order."""
    pending = deque(popen for popen in popens if popen.poll() is None)
    escalation = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)
    stopping: dict[subprocess.Popen, tuple[int, float]] = {}  # popen -> (signals sent, when the next is due)
    while pending or stopping:
        while pending and len(stopping) < at_once:
            stopping[pending.popleft()] = (0, 0.0)
        now = time.monotonic()
        for popen, (sent, due) in list(stopping.items()):
            if popen.poll() is not None:
                del stopping[popen]
            elif now >= due and sent < len(escalation):
                try:
                    popen.send_signal(escalation[sent])
                except ProcessLookupError:
                    pass
                stopping[popen] = (sent + 1, now + grace)
        time.sleep(0.02)
    return [popen.wait() for popen in popens]


def exit_reason(code: int) -> str:
    """``exit code N`` or ``killed by SIGNAME`` for a ``Popen.returncode``."""
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def wait_until(predicate, timeout: float, interval: float = 0.05) -> bool:
    """Poll ``predicate`` until it is true or ``timeout`` seconds pass; returns its last value."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value or time.monotonic() > deadline:
            return bool(value)
        time.sleep(interval)
