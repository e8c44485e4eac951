"""Shared fixtures: every test runs with the project's ROS environment (loopback DDS profile) in a ROS
domain of its own, and every process a test starts is stopped when the test ends, pass or fail."""

from __future__ import annotations

import os
import sys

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


@pytest.fixture
def processes(tmp_path, ros_domain):
    """A :class:`ProcessGroup` whose processes log under ``tmp_path/logs`` and are stopped at teardown."""
    with ProcessGroup(tmp_path / "logs", env=os.environ.copy(), grace=5.0) as group:
        yield group


@pytest.fixture
def rclpy_context(ros_domain):
    """rclpy initialised in this process, in the test's domain; shut down at teardown."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    yield context
    context.try_shutdown()


PYTHON = sys.executable
