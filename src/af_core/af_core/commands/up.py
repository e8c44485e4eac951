"""Start the whole graph from one ROS 2 parameter file, show it live, stop it with Ctrl-C.

Starts each node as its own process through its executable, with '--ros-args --params-file' the node sections of
CONFIG (LOG_DIR/params/graph.yaml) and a generated parameter file of its own: the sim, the cameras (source
depth), one detector per observer, the transformer, the predictor (with --model), the recorder (with --record)
and the Foxglove bridge (with --foxglove: the graph's /af/ topics, TF and the robot model over Foxglove's
WebSocket protocol). The sim
starts last, when every node's subscriptions are up. Node output goes to out/up/logs/<node>.log and to the
console as "[node] line"; the terminal shows a live table per observer (predictions with --model, AF beside EF
with two models; windows otherwise), and the nodes' [INFO] lines go to their log files only while it does.

A node that dies, or hangs (no heartbeat for heartbeat_timeout_s), is named with how it ended and its last log
lines and restarted or the graph stopped (on_node_exit under launcher:; the recorder is never restarted).
The nodes stop themselves when af up is gone, SIGKILL included (their lifeline). SIGINT/SIGTERM stop the
nodes newest first (SIGINT, SIGTERM, SIGKILL after grace_s). Exit code 0 when every node ended cleanly, 1
otherwise, 2 for a bad configuration, 3 when the graph did not come up.

Examples:
  af up                                   # the default live configuration, all twelve observers
  af up --observers 0,180 --model out/quick/models/multi-fixed-sim-af.afm
  af up --observers 0,180 --model af.afm --model ef.afm   # an AF and an EF model side by side
  af up my_graph.yaml --source depth --observers 0 --lockstep --record out/bag_live
  af up --observers 0,90 --foxglove        # and open ws://127.0.0.1:8765 in the Foxglove app
  af up --observers 0 --namespace /robot1 -r /tf:=tf   # topics under /robot1/af/..., TF on /robot1/tf
"""

from __future__ import annotations

import argparse

from af_core import topics
from af_core.arguments import existing_file, int_in, output_dir
from af_core.cli import UsageError

HELP = "start the whole graph from one parameter file, watch it live, stop it with Ctrl-C"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "config", nargs="?", type=existing_file, help="ROS 2 parameter file (default: af_core's data/graph.yaml)"
    )
    parser.add_argument("--observers", help="'all' or viewpoints in degrees like 0,30,-90")
    parser.add_argument(
        "--source", choices=("sim", "depth", "both"), help="detector input: sim ground truth, depth cameras or both"
    )
    parser.add_argument(
        "--model",
        action="append",
        metavar="MODEL",
        help="model file from 'af train': starts the predictor and the live table; twice (or a pair AF,EF): an AF "
        "and an EF model, recognised side by side",
    )
    parser.add_argument("--record", metavar="DIR", help="also record the graph into this new bag directory")
    parser.add_argument(
        "--lockstep", action="store_true", default=None, help="the sim waits for every depth detector at each tick"
    )
    parser.add_argument(
        "--trials", type=int_in(1), help="trials per action and object, then stop (default: until Ctrl-C)"
    )
    parser.add_argument("--log-dir", help="directory of logs/ and params/ (default out/up)")
    parser.add_argument("--on-node-exit", choices=("restart", "stop"), help="what a dying node does to the graph")
    parser.add_argument(
        "--foxglove",
        nargs="?",
        const=topics.FOXGLOVE_PORT,
        type=int_in(1, 65535),
        metavar="PORT",
        help="also serve the graph to the Foxglove app over its WebSocket protocol "
        f"(default port {topics.FOXGLOVE_PORT})",
    )
    parser.add_argument(
        "--foxglove-host",
        metavar="ADDRESS",
        help="address the Foxglove server binds (default 127.0.0.1, this machine only; any other is your choice and "
        "exposes the graph to whoever reaches it)",
    )
    parser.add_argument(
        "--namespace",
        metavar="NS",
        help="start every node in this namespace (-r __ns:=NS): the graph's own topics move to NS/af/...; "
        "/clock, /tf, /tf_static, /robot_description and /diagnostics stay (default: the root namespace)",
    )
    parser.add_argument(
        "-r",
        "--remap",
        action="append",
        metavar="[NODE:]FROM:=TO",
        help="a remapping rule given to every node (or to NODE only), as ros2 run's --ros-args -r; repeat for more "
        "(replaces the parameter file's 'remap')",
    )


def options(args: argparse.Namespace) -> dict:
    return {
        "observers": args.observers,
        "source": args.source,
        "model": args.model,
        "record": args.record,
        "lockstep": args.lockstep,
        "trials": args.trials,
        "log_dir": args.log_dir,
        "on_node_exit": args.on_node_exit,
        "foxglove": args.foxglove,
        "foxglove_host": args.foxglove_host,
        "namespace": args.namespace,
        "remap": args.remap,
    }


def graph_from(args: argparse.Namespace):
    from af_core import launcher

    try:
        return launcher.build_graph(launcher.GraphDescription.from_file(args.config, options(args)))
    except launcher.ConfigError as error:
        raise UsageError(str(error)) from None


def run(args: argparse.Namespace) -> int:
    from af_core import launcher

    graph = graph_from(args)
    if args.log_dir:
        output_dir(args.log_dir, "--log-dir")
    for node in graph.nodes:
        if not node.executable.exists():
            raise UsageError(f"node executable {node.executable} is missing: run ./dev setup")
    return launcher.run_graph(graph, launcher.Console())
