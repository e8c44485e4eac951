"""The ROS 2 environment every process of the AF mirror system runs in.

One function, :func:`configure`, is called before ``rclpy.init`` by every node, command, test and benchmark.
It selects Fast DDS, keeps DDS on the loopback interface with the project's own profile, and points the
ament index at the virtual environment (the PyPI ROS 2 wheels do not set ``AMENT_PREFIX_PATH``).

Users who run a graph across machines set ``AF_DDS_LOOPBACK=0`` and provide their own Fast DDS profile.
"""

from __future__ import annotations

import fcntl
import itertools
import os
import stat
import sys
import tempfile
import time
from collections.abc import Iterator, MutableMapping
from contextlib import contextmanager
from importlib import resources
from pathlib import Path

LOOPBACK_SWITCH = "AF_DDS_LOOPBACK"
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
DISCOVERY_OVERRIDES = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY")


def loopback_profile_path() -> str:
    """Absolute path of the project's loopback-only Fast DDS XML profile."""
    return str(resources.files("af_core") / "data" / "fastdds-loopback.xml")


def loopback_enabled(environ: MutableMapping[str, str] | None = None) -> bool:
    """Whether the loopback profile applies: always, unless ``AF_DDS_LOOPBACK`` is ``0``/``false``/``off``."""
    environ = os.environ if environ is None else environ
    return environ.get(LOOPBACK_SWITCH, "1").strip().lower() not in ("0", "false", "off", "no")


def configure(environ: MutableMapping[str, str] | None = None) -> MutableMapping[str, str]:
    """Set the variables a ROS 2 process of this project needs, in ``environ`` (default: this process).

    Must run before the first DDS participant is created (before ``rclpy.init``). Child processes inherit
    the result, so passing ``os.environ.copy()`` and handing it to ``subprocess`` works too.
    Returns ``environ``.
    """
    environ = os.environ if environ is None else environ
    environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    prefixes = [p for p in environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        environ["AMENT_PREFIX_PATH"] = os.pathsep.join([sys.prefix, *prefixes])
    if loopback_enabled(environ):
        profile = loopback_profile_path()
        for name in PROFILE_VARIABLES:
            environ[name] = profile
        # rmw_fastrtps's own localhost mode and static peers add transports of their own on top of the
        # profile, and those bind 0.0.0.0 and the external interface (measured): the profile alone decides.
        for name in DISCOVERY_OVERRIDES:
            environ.pop(name, None)
    return environ


DOMAIN_LOCK_DIR = Path(tempfile.gettempdir()) / "af-ros-domains"
DOMAIN_RANGE = range(1, 101)
"""Domain ids handed out by :func:`reserve_domain`; their RTPS ports (7400 + 250 * id + offsets) stay below
the Linux ephemeral port range."""
DOMAIN_REUSE_S = 30.0
"""Seconds after its release before a domain is handed out again (longer than Fast DDS's default lease, 20 s)."""
_reservations = itertools.count()


def _released_at(text: str) -> float:
    """The release time a domain's lock file holds (0 if none: never used, or written by an older version)."""
    try:
        return float(text.strip())
    except ValueError:
        return 0.0


class DomainLockError(RuntimeError):
    """The domain lock directory or a lock file in it is not what this module made (a planted symlink, another
    owner): refused rather than followed."""


def _lock_directory() -> int:
    """A descriptor of ``DOMAIN_LOCK_DIR``, created with mode 0700 if absent (made 0700 if it is ours), refused
    when it is a symlink or not ours. The lock files are opened relative to it: the checked directory is the one
    used."""
    try:
        DOMAIN_LOCK_DIR.mkdir(mode=0o700, parents=True, exist_ok=True)
        fd = os.open(DOMAIN_LOCK_DIR, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError as error:
        raise DomainLockError(
            f"ROS domain lock directory {DOMAIN_LOCK_DIR} cannot be opened ({error.strerror}): is it a symbolic "
            "link or a file? Remove it to let it be made again"
        ) from None
    info = os.fstat(fd)
    if info.st_uid != os.geteuid():
        os.close(fd)
        raise DomainLockError(
            f"ROS domain lock directory {DOMAIN_LOCK_DIR} belongs to uid {info.st_uid}, not to this user: refusing "
            "it (another user's, or planted); remove it to let it be made again"
        )
    if info.st_mode & 0o077:
        os.fchmod(fd, 0o700)  # made by an older version with the umask's mode: nobody else needs to write there
    return fd


def _open_lock(directory: int, domain: int) -> int:
    """The lock file of ``domain`` opened for reading and writing without following a symlink planted there."""
    name = f"{domain}.lock"
    flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
    try:
        fd = os.open(name, flags, 0o600, dir_fd=directory)
    except OSError as error:
        raise DomainLockError(
            f"ROS domain lock {DOMAIN_LOCK_DIR / name} cannot be opened ({error.strerror}; a symbolic link there is "
            "refused): remove it"
        ) from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise DomainLockError(f"ROS domain lock {DOMAIN_LOCK_DIR / name} is not a regular file: remove it")
    return fd


@contextmanager
def reserve_domain() -> Iterator[int]:
    """Reserve a ``ROS_DOMAIN_ID`` no other process of this machine holds, for the ``with`` block.

    Tests, benchmarks and demos each run in their own domain, so parallel runs never see each other's
    nodes. The reservation is an advisory file lock, released when the block ends or the process dies. A domain
    released less than ``DOMAIN_REUSE_S`` ago is taken only when no other is free: DDS keeps a participant that
    ended without saying goodbye (a killed node) until its lease expires, and a new run in that domain would
    count the dead node's subscriptions as its own. The lock files live in a directory of this user's that
    others cannot write, and are never opened through a symlink (:class:`DomainLockError`).
    """
    directory = _lock_directory()
    try:
        start = (os.getpid() + next(_reservations)) % len(DOMAIN_RANGE)
        order = [DOMAIN_RANGE[(start + offset) % len(DOMAIN_RANGE)] for offset in range(len(DOMAIN_RANGE))]
        for fresh_only in (True, False):
            for domain in order:
                handle = os.fdopen(_open_lock(directory, domain), "r+")
                try:
                    fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    handle.close()
                    continue
                handle.seek(0)
                if fresh_only and time.time() - _released_at(handle.read(64)) < DOMAIN_REUSE_S:
                    fcntl.flock(handle, fcntl.LOCK_UN)
                    handle.close()
                    continue
                try:
                    yield domain
                finally:
                    handle.seek(0)
                    handle.truncate()
                    handle.write(f"{time.time():.3f}\n")
                    handle.flush()
                    fcntl.flock(handle, fcntl.LOCK_UN)
                    handle.close()
                return
    finally:
        os.close(directory)
    raise RuntimeError(f"every ROS domain id in {DOMAIN_RANGE.start}..{DOMAIN_RANGE.stop - 1} is reserved")
