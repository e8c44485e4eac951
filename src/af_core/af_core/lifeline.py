"""The lifeline between a launcher and each process it starts: the child stops when its launcher is gone, and
beats so that the launcher notices when it hangs.

The launcher keeps one end of a Unix socket pair per child; the child inherits the other end (its number, the
launcher's PID and the grace period in ``AF_LIFELINE``). The socket closes when the launcher process ends,
however it ends (SIGKILL included), whichever of its threads started the child. A thread of the child blocks on
it and, at end of file, stops the child the way the launcher would have: SIGINT, then SIGTERM, then SIGKILL,
each after the grace period, so a recorder still finishes its bag. The child's node writes a byte every
:data:`HEARTBEAT_PERIOD_S` from its executor (``af_core.node.run``): a stopped or stuck executor stops beating.

Why not ``PR_SET_PDEATHSIG``: it fires when the *thread* that forked the child ends, not the process (a restart
from a helper thread would kill the node when that thread returns), it needs ``preexec_fn``, which is unsafe in
a process with threads (the launcher has reader and rclpy threads), and it delivers one signal at once, with no
grace for a clean stop. The lifeline's limit: a child that is stopped (SIGSTOP) or wedged while holding the GIL
when its launcher dies reacts only once it runs again.
"""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from dataclasses import dataclass, field

ENV = "AF_LIFELINE"
HEARTBEAT_PERIOD_S = 0.5
"""Seconds between a node's heartbeats."""


@dataclass
class Lifeline:
    """The launcher's end of one child's lifeline: ``env`` and ``pass_fds`` go to ``subprocess.Popen``."""

    grace_s: float
    sock: socket.socket = field(init=False, repr=False)
    child: socket.socket = field(init=False, repr=False)
    last_beat: float | None = None
    """``time.monotonic()`` of the last heartbeat read; None before the first."""

    def __post_init__(self) -> None:
        # Both ends are created non-inheritable; only the child's end is passed, to that child alone.
        self.sock, self.child = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.setblocking(False)

    @property
    def env(self) -> dict[str, str]:
        return {ENV: f"{self.child.fileno()},{os.getpid()},{self.grace_s}"}

    @property
    def pass_fds(self) -> tuple[int]:
        return (self.child.fileno(),)

    def started(self) -> None:
        """Close the child's end here once the child holds it: the socket must close when we end."""
        self.child.close()

    def read_beats(self) -> float | None:
        """Read every heartbeat waiting; returns the time of the last one seen so far."""
        while True:
            try:
                data = self.sock.recv(4096)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            if not data:
                break  # the child ended; its exit code tells the rest
            self.last_beat = time.monotonic()
        return self.last_beat

    def close(self) -> None:
        self.child.close()
        self.sock.close()


class Held:
    """The child's end: a watcher thread stops this process when the launcher is gone; :meth:`beat` beats."""

    def __init__(self, sock: socket.socket, launcher_pid: int, grace_s: float):
        self.sock = sock
        self.sock.setblocking(True)
        self.launcher_pid, self.grace_s = launcher_pid, grace_s
        threading.Thread(target=self._watch, name="af-lifeline", daemon=True).start()

    def beat(self) -> None:
        try:
            self.sock.send(b".", socket.MSG_DONTWAIT)
        except OSError:  # a full buffer (nobody reads) or a launcher gone: the watcher handles the latter
            pass

    def _watch(self) -> None:
        while True:
            try:
                if not self.sock.recv(64):
                    break
            except InterruptedError:
                continue
            except OSError:
                break
        try:
            print(f"launcher (pid {self.launcher_pid}) is gone: stopping", flush=True)
        except OSError:  # our output was a pipe to the launcher: gone with it
            pass
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            os.kill(os.getpid(), sig)
            time.sleep(self.grace_s)  # this thread dies with the process once it has stopped


_held: Held | None = None


def hold() -> Held | None:
    """Take this process's lifeline from the environment (once; later calls return the same); None when the
    process was not started with one. The variable is removed, so nothing this process starts inherits it."""
    global _held
    value = os.environ.pop(ENV, None)
    if _held is not None or value is None:
        return _held
    fd, launcher_pid, grace_s = value.split(",")
    try:
        sock = socket.socket(fileno=int(fd))
    except OSError:  # not a socket: a variable that outlived its descriptor, not a lifeline
        return None
    if sock.family != socket.AF_UNIX:
        sock.detach()
        return None
    _held = Held(sock, int(launcher_pid), float(grace_s))
    return _held
