"""Run the graph smoke path: two node processes exchange every af_msgs type over DDS.

A talker publishes --count rounds of one message of each af_msgs type; a listener in another process checks
every field of every message. While both run, their sockets are checked to be bound to loopback only.
Prints a table and writes result.json and report.md to --out.

Examples:
  af smoke
  af smoke --count 200 --out /tmp/smoke"""

from __future__ import annotations

import argparse
import json
import os
import sys

from af_core.arguments import int_in, output_dir

HELP = "exchange every af_msgs type between two node processes and check DDS stays on loopback"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--count", type=int_in(1), default=50, help="rounds of messages (default 50)")
    parser.add_argument(
        "--out", default="out/smoke", metavar="DIR", help="directory for result.json and report.md (default out/smoke)"
    )


def run(args: argparse.Namespace) -> int:
    from af_core import ros_env
    from af_core.processes import ProcessGroup, wait_until
    from af_core.sockets import bound_sockets, non_loopback_sockets

    out = output_dir(args.out, "--out")
    received_path = out / "received.json"
    received_path.unlink(missing_ok=True)
    with ros_env.reserve_domain() as domain:
        env = ros_env.configure(dict(os.environ, ROS_DOMAIN_ID=str(domain)))
        smoke = [sys.executable, "-m", "af_core.smoke"]
        with ProcessGroup(out / "logs", env=env) as group:
            listener = group.start(
                "listener", [*smoke, "listener", "--count", str(args.count), "--out", str(received_path)]
            )
            talker = group.start("talker", [*smoke, "talker", "--count", str(args.count), "--period", "0.02"])
            wait_until(lambda: len(bound_sockets(talker.pid)) >= 2 or not talker.running(), timeout=30)
            sockets = bound_sockets(talker.pid) + bound_sockets(listener.pid)
            offenders = non_loopback_sockets(talker.pid) + non_loopback_sockets(listener.pid)
            talker_code = talker.popen.wait(timeout=120)
            listener_code = listener.popen.wait(timeout=120)
    if not received_path.exists():
        print(f"listener wrote no result (exit {listener_code}):\n{listener.log_tail()}", file=sys.stderr)
        return 1
    received = json.loads(received_path.read_text())
    rows = [(v["type"], v["expected"], v["received"], v["intact"], v["latency_ms_p50"]) for v in received.values()]
    ok = talker_code == 0 and listener_code == 0 and not offenders and all(r[1] == r[3] for r in rows)
    table = ["| message type | sent | received | intact | latency p50 (ms) |", "|---|---:|---:|---:|---:|"]
    table += [f"| {t} | {s} | {r} | {i} | {lat:.2f} |" for t, s, r, i, lat in rows]
    socket_line = (
        f"{len(sockets)} DDS sockets of the two processes, all on loopback"
        if not offenders
        else f"NON-LOOPBACK sockets: {offenders}"
    )
    summary = {
        "ok": ok,
        "domain": domain,
        "messages": received,
        "sockets": len(sockets),
        "non_loopback_sockets": [vars(s) for s in offenders],
    }
    (out / "result.json").write_text(json.dumps(summary, indent=2))
    report = [
        "# Graph smoke run",
        "",
        f"ROS domain {domain}, two processes (talker, listener), {args.count} rounds.",
        "",
        *table,
        "",
        socket_line,
        "",
        f"Result: {'PASS' if ok else 'FAIL'}",
        "",
    ]
    (out / "report.md").write_text("\n".join(report))
    print("\n".join(table))
    print(socket_line)
    print(f"{'PASS' if ok else 'FAIL'}: report {out / 'report.md'}")
    return 0 if ok else 1
