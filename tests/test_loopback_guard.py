"""DDS must bind nothing but loopback: checked on real node processes started by the tests."""

import subprocess
import textwrap

from af_core.processes import wait_until
from af_core.sockets import bound_sockets, is_loopback, non_loopback_sockets
from helpers import PYTHON


def test_is_loopback():
    assert is_loopback("127.0.0.1") and is_loopback("127.5.0.9") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("::") and not is_loopback("10.1.2.3")


def test_guard_detects_a_wildcard_bind(processes):
    # A plain socket bound to every interface (nothing is sent): the guard must report it.
    code = (
        "import socket, time; s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(('0.0.0.0', 0)); "
        "print('bound', flush=True); time.sleep(60)"
    )
    proc = processes.start("wildcard", [PYTHON, "-c", code])
    assert wait_until(lambda: "bound" in proc.log_tail(), timeout=20)
    offenders = non_loopback_sockets(proc.pid)
    assert [s.address for s in offenders] == ["0.0.0.0"]


def test_dds_node_binds_only_loopback(processes):
    code = textwrap.dedent("""
        from af_core import ros_env
        ros_env.configure()
        import rclpy
        rclpy.init()
        node = rclpy.create_node("guarded")
        pub = node.create_publisher(__import__("std_msgs.msg").msg.String, "/af/guard", 10)
        print("spinning", flush=True)
        rclpy.spin(node)
    """)
    proc = processes.start("guarded", [PYTHON, "-c", code])
    assert wait_until(lambda: "spinning" in proc.log_tail(), timeout=30), proc.log_tail()
    # The participant opens its sockets on creation; give discovery a moment to open the rest.
    assert wait_until(lambda: len(bound_sockets(proc.pid)) >= 2, timeout=10)
    subprocess.run(["sleep", "1"], check=True)
    sockets = bound_sockets(proc.pid)
    assert any(s.kind == "udp" for s in sockets), sockets
    assert non_loopback_sockets(proc.pid) == [], sockets
