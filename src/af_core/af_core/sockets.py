"""Which network addresses a process has bound: the check behind the loopback guarantee."""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass

import psutil


@dataclass(frozen=True)
class BoundSocket:
    """One socket of a process: kind (``udp``/``tcp``), local address and port, owning pid."""

    kind: str
    address: str
    port: int
    pid: int


def bound_sockets(pid: int, include_children: bool = True) -> list[BoundSocket]:
    """Internet sockets (IPv4 and IPv6, UDP and TCP) that process ``pid`` (and its children) has bound."""
    process = psutil.Process(pid)
    processes = [process] + (process.children(recursive=True) if include_children else [])
    found = []
    for proc in processes:
        try:
            connections = proc.net_connections(kind="inet")
        except (psutil.NoSuchProcess, psutil.ZombieProcess):
            continue
        for conn in connections:
            if not conn.laddr:
                continue
            kind = "udp" if conn.type == 2 else "tcp"  # socket.SOCK_DGRAM == 2
            found.append(BoundSocket(kind, conn.laddr.ip, conn.laddr.port, proc.pid))
    return found


def is_loopback(address: str) -> bool:
    """True for 127.0.0.0/8 and ::1; false for wildcard binds (0.0.0.0, ::), which listen on every interface."""
    return ipaddress.ip_address(address.split("%", 1)[0]).is_loopback


def non_loopback_sockets(pid: int, include_children: bool = True) -> list[BoundSocket]:
    """The sockets of ``pid`` bound to anything but a loopback address (an empty list is the goal)."""
    return [s for s in bound_sockets(pid, include_children) if not is_loopback(s.address)]
