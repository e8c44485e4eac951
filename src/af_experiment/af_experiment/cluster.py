"""The Dask cluster an experiment runs on: a local one started and stopped with the command, or an existing one.

The local cluster listens on 127.0.0.1 only (scheduler, nannies, workers), with no dashboard unless asked for
(then on 127.0.0.1 too). Its workers are processes with one thread each: a graph task runs its graph's launcher in
the worker's process, and one graph per worker keeps a worker's CPU for that graph's nodes.
"""

from __future__ import annotations

import contextlib
import importlib.util
import logging
import os
import re
import socket
from collections.abc import Iterator
from dataclasses import dataclass

from af_core.cli import UsageError
from af_experiment.experiment import Plan

CONNECT_TIMEOUT_S = 5.0
"""How long to wait for an existing scheduler's port, then for its handshake, before giving up (the command exits 2
within 15 s, its imports included)."""
SCHEDULER = re.compile(r"^tcp://(?P<host>\[[0-9a-fA-F:]+\]|[A-Za-z0-9.-]+):(?P<port>\d{1,5})$")


def cores() -> int:
    """The CPU cores this process may run on."""
    return len(os.sched_getaffinity(0))


def default_workers(graph_plan: Plan) -> tuple[int, str]:
    """How many local workers an experiment gets by default, and why: one per core, no more than there are graph
    stages (a graph keeps about one core busy: its sim, cameras and detectors run in lockstep, one after
    another), at least one."""
    n_cores, graphs = cores(), len(graph_plan.graphs)
    workers = max(1, min(n_cores, graphs))
    return workers, f"{n_cores} cores, {graphs} graph stages: one graph per core"


@dataclass
class Cluster:
    """A connected client and what the plan line says about the cluster."""

    client: object
    description: str


def check_scheduler(address: str) -> str:
    """``address`` if it is a ``tcp://HOST:PORT`` address; raises :class:`UsageError` otherwise."""
    found = SCHEDULER.match(address)
    if not found or not 0 < int(found["port"]) < 65536:
        raise UsageError(f"--scheduler {address}: expected a Dask scheduler address tcp://HOST:PORT")
    return address


def _reach(address: str) -> None:
    """Raise :class:`UsageError` unless something accepts connections at ``address``'s port: a refused or silent
    port fails here at once or within the timeout, before Dask is imported and retries."""
    found = SCHEDULER.match(address)
    host = found["host"].strip("[]")
    try:
        with socket.create_connection((host, int(found["port"])), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as error:
        raise UsageError(f"--scheduler {address}: no Dask scheduler answered ({error.strerror or error})") from None


def _quiet() -> None:
    # The run prints its own lines, failures included; Dask's logging (worker start, closing comms, a failed
    # task once more) would bury them.
    for name in ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


@contextlib.contextmanager
def open_cluster(workers: int | None, scheduler: str | None, dashboard: bool) -> Iterator[Cluster]:
    """A client of a local cluster of ``workers`` processes (started here, stopped when the block ends) or of the
    scheduler at ``scheduler``. Raises :class:`UsageError` for an unreachable scheduler or a dashboard that
    cannot be served."""
    if scheduler is not None:
        _reach(check_scheduler(scheduler))
    import dask
    from distributed import Client, LocalCluster

    _quiet()
    if dashboard and importlib.util.find_spec("bokeh") is None:
        raise UsageError("--dashboard: Dask's dashboard needs the bokeh package, which is not installed")
    # A worker that dies fails its task at once (no silent re-run by the scheduler): the experiment retries it
    # itself, on another worker, and counts the attempt.
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as error:
                raise UsageError(
                    f"--scheduler {scheduler}: no Dask scheduler answered within {CONNECT_TIMEOUT_S:.0f} s ({error})"
                ) from None
            with client:
                found = client.scheduler_info()["workers"]
                threads = sum(w.get("nthreads", 1) for w in found.values())
                yield Cluster(client, f"the cluster at {scheduler}: {len(found)} workers, {threads} threads")
            return
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0" if dashboard else None,
            # Without the dashboard the scheduler still serves its health routes over HTTP, by default on port
            # 8787: a random loopback port instead, so that a second run on this host neither warns nor moves.
            scheduler_kwargs=None if dashboard else {"dashboard_address": "127.0.0.1:0"},
            memory_limit=0,  # the graphs' node processes are not the worker's: Dask would misjudge a worker's share
            silence_logs=logging.CRITICAL,  # a failed task is reported by the run itself
        )
        with cluster, Client(cluster) as client:
            where = f"; dashboard {client.dashboard_link}" if dashboard else ""
            yield Cluster(client, f"{workers} local worker processes on 127.0.0.1{where}")
