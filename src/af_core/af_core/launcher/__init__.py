"""The launcher: one graph description, one command, the whole graph (``af up``, ``af graph``, the experiment).

In parts with one job each:

- :mod:`~af_core.launcher.config`: the parameter file, checked against the node kinds' declarations
  (:mod:`af_core.declaration`), and the launcher's own settings as a parameter table;
- :mod:`~af_core.launcher.description`: a graph as data (:class:`GraphDescription`), from a parameter file or
  made in code, checked when it is made;
- :mod:`~af_core.launcher.graph`: the graph built from it: nodes, parameters, topics, readiness;
- :mod:`~af_core.launcher.supervision`: start until ready, supervise, shut down;
- :mod:`~af_core.launcher.console` and :mod:`~af_core.launcher.live`: the terminal and the live view.

What other packages use is named here. Nothing imports rclpy at module level: ``af graph`` and the validation run
without ROS.
"""

from af_core.launcher.config import ConfigError
from af_core.launcher.console import Console
from af_core.launcher.description import GraphDescription
from af_core.launcher.graph import Graph, NodeSpec, build_graph, describe
from af_core.launcher.supervision import EXIT_STARTUP, Stop, run_graph

__all__ = [
    "EXIT_STARTUP",
    "ConfigError",
    "Console",
    "Graph",
    "GraphDescription",
    "NodeSpec",
    "Stop",
    "build_graph",
    "describe",
    "run_graph",
]
