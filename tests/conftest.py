"""Shared fixtures: every test runs with the project's ROS environment (loopback DDS profile) in a ROS
domain of its own, and every process a test starts is stopped when the test ends, pass or fail."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from af_core import ros_env
from af_core.processes import ProcessGroup

ros_env.configure()


@pytest.fixture(autouse=True)
def ros_domain(monkeypatch) -> int:
    """A ``ROS_DOMAIN_ID`` reserved for this test alone (also exported to the processes it starts)."""
    with ros_env.reserve_domain() as domain:
        monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
        yield domain


@pytest.fixture(autouse=True)
def no_flushed_denormals():
    """Commands run in this process (``af_core.cli.main``) configure torch for themselves, and flushing denormal
    floats to zero is process-wide CPU state: hypothesis refuses to draw floats under it. Undo it after each test."""
    yield
    if "torch" in sys.modules:
        sys.modules["torch"].set_flush_denormal(False)


@pytest.fixture
def processes(tmp_path, ros_domain):
    """A :class:`ProcessGroup` whose processes log under ``tmp_path/logs`` and are stopped at teardown."""
    with ProcessGroup(tmp_path / "logs", env=os.environ.copy(), grace=5.0) as group:
        yield group


@pytest.fixture
def memory_limit() -> int:
    """Caps this process's address space (RLIMIT_AS) at what it maps now plus ``MEMORY_BUDGET`` for the test,
    so that reading a hostile input that allocates from a size it declares fails with MemoryError instead of
    exhausting the machine; the old limit is restored afterwards. Yields the budget in bytes."""
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    with open("/proc/self/statm") as statm:
        mapped = int(statm.read().split()[0]) * resource.getpagesize()
    limit = mapped + MEMORY_BUDGET
    resource.setrlimit(resource.RLIMIT_AS, (limit if hard == resource.RLIM_INFINITY else min(limit, hard), hard))
    try:
        yield MEMORY_BUDGET
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


MEMORY_BUDGET = 1 << 30


@pytest.fixture
def rclpy_context(ros_domain):
    """rclpy initialised in this process, in the test's domain; shut down at teardown."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    yield context
    context.try_shutdown()


PYTHON = sys.executable


@pytest.fixture
def small_disk(tmp_path):
    """A directory on a file system of its own, 4 MiB (tmpfs), to fill up: a full disk without filling the
    machine's. Needs the right to mount (root, as in CI); skipped where there is none. Unmounted at teardown.
    ``small_disk.fill(leave)`` fills it until about ``leave`` bytes are free."""
    mount = tmp_path / "disk"
    mount.mkdir()
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mount)], capture_output=True)
    if made.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {made.stderr.decode().strip()}")
    try:
        yield SmallDisk(mount)
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


class SmallDisk(type(Path())):
    """The small disk's mount point, a path that can fill its own file system."""

    def fill(self, leave: int) -> None:
        stats = os.statvfs(self)
        (self / "filler").write_bytes(b"\0" * max(0, stats.f_bavail * stats.f_frsize - leave))
