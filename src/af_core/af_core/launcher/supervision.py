"""Running a graph: start its nodes until it is ready, supervise them, shut them down.

:func:`run_graph` does the three in turn on one :class:`GraphRun`, the state of the running graph. Every node
runs in its own process, or with the other nodes of its observer in a container (``launcher: compose``;
:class:`af_core.processes.ProcessGroup`), restarted or the graph stopped as its :func:`process_policy` says;
the sim starts last, once every other node's subscriptions have matched.

The launcher runs in ``af up``'s process or in another program's (``af experiment``'s tasks, in a worker thread):
in the main thread SIGINT and SIGTERM stop the graph; in any thread :meth:`Stop.request` does. Its nodes hold a
lifeline to the process that started them (:mod:`af_core.lifeline`): they stop themselves when it is gone.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from af_core import names
from af_core.launcher.console import Console
from af_core.launcher.graph import Graph, NodeSpec, ProcessSpec, own_subscriptions, readiness, watch_rules
from af_core.launcher.live import LiveWatch
from af_core.processes import ManagedProcess, Policy, ProcessGroup, exit_reason

EXIT_STARTUP = 3
"""Exit code of a graph whose subscriptions stopped coming up for ``ready_timeout_s`` (the sim never started):
a node hung or died at start-up. Starting the same graph again is safe (``af experiment`` does, once)."""
DRAIN_S = 2.5
"""Seconds the launcher keeps listening after the sim's schedule is done, before it stops the graph."""


@dataclass
class Stop:
    """A request to stop a running graph, from a signal (in the main thread) or from another thread."""

    reason: str | None = None
    """Why, once requested: the signal's name (``SIGINT``) or the caller's words."""

    def request(self, reason: str) -> None:
        self.reason = self.reason or reason


@dataclass
class StartupProgress:
    """Whether a starting graph has stalled: no further subscription matched for ``timeout_s`` seconds.

    A loaded machine brings forty nodes up slowly, one subscription after another; a hung node brings nothing more
    up. So the timeout runs from the last subscription that matched, not from the start of the graph.
    """

    timeout_s: float
    matched: int = -1
    since: float = 0.0

    def stalled(self, matched: int, now: float) -> bool:
        """``matched``: subscriptions matched so far; ``now``: seconds of a monotonic clock."""
        if matched > self.matched:
            self.matched, self.since = matched, now
        return now - self.since >= self.timeout_s


def node_policy(node: NodeSpec, settings: Mapping[str, Any]) -> Policy:
    """How the launcher supervises ``node``: restarted up to ``max_restarts`` times with ``on_node_exit: restart``
    (never the recorder: its bag cannot be continued, so a recording that ended early fails the graph), killed as
    hung after ``heartbeat_timeout_s`` without a heartbeat (the first one due within ``ready_timeout_s`` of its
    start), and with ``trials`` the sim's exit code 0 is the graph's work done."""
    restart = settings["on_node_exit"] == "restart" and node.kind != "recorder"
    return Policy(
        respawn=settings["max_restarts"] if restart else 0,
        heartbeat_timeout_s=float(settings["heartbeat_timeout_s"]),
        first_heartbeat_s=float(settings["ready_timeout_s"]),
        done_on_success=node.kind == "sim" and bool(settings["trials"]),
    )


def process_policy(spec: ProcessSpec, settings: Mapping[str, Any]) -> Policy:
    """How the launcher supervises the process ``spec``: its node's :func:`node_policy`; a container's nodes share
    one (restarted together, as often as the strictest of them allows)."""
    policies = [node_policy(node, settings) for node in spec.nodes]
    return replace(
        policies[0],
        respawn=min(p.respawn for p in policies),
        done_on_success=any(p.done_on_success for p in policies),
    )


def why_not(spec: ProcessSpec, process: ManagedProcess) -> str:
    """Why ``process``, running ``spec``, is not started again."""
    if any(node.kind == "recorder" for node in spec.nodes):
        return f"{process.name} is never restarted (a recording cannot be continued)"
    if not process.policy.respawn:
        return "on_node_exit=stop"
    return f"max_restarts={process.policy.respawn} reached"


def write_overrides(node: NodeSpec, directory: Path) -> Path:
    """The node's own parameter file (what the launcher decides for it), after the configuration's."""
    import yaml

    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{node.name}.yaml"
    path.write_text(yaml.safe_dump({node.full_name: {"ros__parameters": node.overrides}}, sort_keys=True))
    return path


@dataclass
class GraphRun:
    """One running graph: its processes, the launcher's watch node and how the run went so far."""

    graph: Graph
    console: Console
    group: ProcessGroup
    watch: LiveWatch
    began: float
    parameters: Path
    """The description's node sections as a ROS 2 parameter file, every node's first."""
    stop: Stop = field(default_factory=Stop)
    failed: list[str] = field(default_factory=list)
    """Nodes that died or hung while the graph ran (restarted or not)."""
    startup_failed: bool = False

    @property
    def out(self) -> Path:
        return Path(self.graph.settings["log_dir"])

    def start(self, spec: ProcessSpec) -> None:
        overrides = [write_overrides(node, self.out / "params") for node in spec.nodes]
        argv = spec.argv(self.parameters, overrides)
        policy = process_policy(spec, self.graph.settings)
        process = self.group.start(spec.name, argv, echo=self.console.node_line, policy=policy)
        members = f" ({', '.join(node.name for node in spec.nodes)})" if spec.container else ""
        self.console.say(f"[launcher] started {spec.name}{members} (pid {process.pid})")

    def exit_code(self, codes: dict[str, int]) -> int:
        """The graph's exit code from the nodes' (``codes``), naming each node that did not end cleanly."""
        bad = {name: code for name, code in codes.items() if code != 0 and name not in self.failed}
        for name, code in bad.items():
            self.console.say(f"[launcher] {name} did not end cleanly: {exit_reason(code)}")
        if self.startup_failed:
            return EXIT_STARTUP
        return 1 if bad or self.failed else 0


def start_until_ready(run: GraphRun) -> bool:
    """Start every node but the sim, wait until their subscriptions (and the launcher's) have matched, then start
    the sim; False when a stop was requested or the graph did not come up."""
    graph = run.graph
    for spec in graph.processes[:-1]:
        if run.stop.reason:
            return False
        run.start(spec)
    need = readiness(graph.nodes[:-1], own_subscriptions(graph.settings, graph.viewpoints))
    ours = frozenset(node.name for node in graph.nodes)
    startup = StartupProgress(graph.settings["ready_timeout_s"])
    while not run.stop.reason:
        run.watch.spin(0.1)
        matched = sum(min(run.watch.subscribers(t, ours), n) for t, n in need.items())
        if matched == sum(need.values()):
            run.console.say(f"[launcher] graph ready in {time.monotonic() - run.began:.1f} s; starting the sim")
            run.start(graph.processes[-1])
            return True
        if startup.stalled(matched, time.monotonic()) or any(not p.running() for p in run.group.processes):
            break
    if run.stop.reason:
        return False
    missing = [t for t, n in need.items() if run.watch.subscribers(t, ours) < n]
    dead = [f"{p.name} ({exit_reason(p.popen.returncode)})" for p in run.group.processes if not p.running()]
    run.console.say(f"[launcher] the graph did not come up: missing subscribers on {missing[:4]}; dead {dead}")
    run.startup_failed = True
    return False


def supervise(run: GraphRun) -> None:
    """Show the graph live and handle nodes that end or hang, until a stop is requested, the sim's schedule is done
    or a node that may not be restarted ended."""
    by_name = {spec.name: spec for spec in run.graph.processes}
    last_view = 0.0
    warned: set[str] = set()
    while not run.stop.reason:
        run.watch.spin(0.1)
        if time.monotonic() - last_view >= run.graph.settings["view_period_s"]:
            run.console.show(run.watch.state.table(), run.watch.state.plain())
            last_view = time.monotonic()
            for frame in sorted(run.watch.state.shared - warned):
                warned.add(frame)
                run.console.say(
                    f"[launcher] two models predict in the {frame.upper()} frame: the table counts each trial "
                    "once (give one AF and one EF model to see them side by side)"
                )
        for ended in run.group.supervise():
            process = ended.process
            if ended.done:
                run.console.say("[launcher] the sim's schedule is done: stopping the graph")
                # The last windows and predictions follow the last END by the transformer's grace period.
                run.watch.spin(DRAIN_S)
                return
            run.failed.append(process.name)
            tail = "\n".join(f"    {line}" for line in process.log_tail(8).splitlines())
            how = ended.reason if ended.reason.startswith("hung") else f"died: {ended.reason}"
            run.console.say(f"[launcher] {process.name} (pid {process.pid}) {how}; last lines:\n{tail}")
            if ended.restarted is None:
                run.console.say(f"[launcher] {why_not(by_name[process.name], process)}: stopping the graph")
                return
            fresh = ended.restarted
            run.console.say(
                f"[launcher] restarted {process.name} (pid {fresh.pid}, restart {fresh.restarts} of "
                f"{fresh.policy.respawn})"
            )


def shut_down(run: GraphRun) -> dict[str, int]:
    """Stop every node newest first; their exit codes by name."""
    for process in reversed(run.group.processes):
        if process.running():
            run.console.say(f"[launcher] stopping {process.name} (pid {process.pid})")
    codes = run.group.stop()
    run.watch.close()
    return codes


def run_graph(graph: Graph, console: Console, stop: Stop | None = None, domain: int | None = None) -> int:
    """Start the graph, show it live, stop it on ``stop``'s request, on SIGINT/SIGTERM in the main thread, or when
    the sim's schedule is done; ``domain``: its ``ROS_DOMAIN_ID`` (None: the environment's). The exit code: 0 clean,
    1 a node failed, :data:`EXIT_STARTUP` the graph did not come up."""
    from af_core import ros_env

    env = ros_env.configure(dict(os.environ))
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    # The launcher's own rclpy node reads the DDS profile from this process's environment (the same for every
    # graph); its domain it is given, so that graphs in other threads keep theirs.
    os.environ.update({k: v for k, v in env.items() if k != "ROS_DOMAIN_ID"})
    out = Path(graph.settings["log_dir"])
    group = ProcessGroup(out / "logs", env=env, grace=float(graph.settings["grace_s"]))
    placing = names.ros_arguments(graph.settings["namespace"], watch_rules(graph.settings))
    watch = LiveWatch(graph.viewpoints, bool(graph.settings["model"]), int(env.get("ROS_DOMAIN_ID", "0")), placing)
    parameters = graph.description.write(out / "params" / "graph.yaml", graph.settings["namespace"])
    run = GraphRun(graph, console, group, watch, time.monotonic(), parameters, stop or Stop())

    def on_signal(signum, _frame):
        run.stop.request(signal.Signals(signum).name)

    main = threading.current_thread() is threading.main_thread()
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)} if main else {}
    try:
        console.say(f"[launcher] domain {env.get('ROS_DOMAIN_ID', '0')}, logs in {out / 'logs'}, pid {os.getpid()}")
        if console.tty:
            console.say(f"[launcher] the nodes' [INFO] lines go to {out / 'logs'} only, while the table is shown")
        if start_until_ready(run):
            supervise(run)
        if run.stop.reason:
            console.say(f"[launcher] {run.stop.reason}: stopping the graph")
        console.show(run.watch.state.table(), run.watch.state.plain())
        if run.watch.first_prediction is not None:
            console.say(f"[launcher] first prediction {run.watch.first_prediction - run.began:.1f} s after start")
    finally:
        stopped_at = time.monotonic()
        codes = shut_down(run)
        for s, handler in previous.items():
            signal.signal(s, handler)
    code = run.exit_code(codes)
    console.say(f"[launcher] stopped {len(codes)} nodes in {time.monotonic() - stopped_at:.1f} s")
    return code
