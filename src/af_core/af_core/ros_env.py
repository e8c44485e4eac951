"""The ROS 2 environment every process of the AF mirror system runs in.

One function, :func:`configure`, is called before ``rclpy.init`` by every node, command, test and benchmark.
It selects Fast DDS, keeps DDS on the loopback interface with the project's own profile, and points the
ament index at the virtual environment (the PyPI ROS 2 wheels do not set ``AMENT_PREFIX_PATH``).

Users who run a graph across machines set ``AF_DDS_LOOPBACK=0`` and provide their own Fast DDS profile.
"""

from __future__ import annotations

import os
import sys
from collections.abc import MutableMapping
from importlib import resources

LOOPBACK_SWITCH = "AF_DDS_LOOPBACK"
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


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
        environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return environ
