"""The launcher: one YAML parameter file, one command, the whole graph (``af up``, ``af graph``).

In parts with one job each:

- :mod:`~af_core.launcher.config`: the parameter file, checked against the node kinds' declarations
  (:mod:`af_core.declaration`) and the launcher's own settings;
- :mod:`~af_core.launcher.graph`: the graph built from it: nodes, parameters, topics, readiness;
- :mod:`~af_core.launcher.supervision`: start until ready, supervise, shut down;
- :mod:`~af_core.launcher.console` and :mod:`~af_core.launcher.live`: the terminal and the live view.

What other packages use is named here. Nothing imports rclpy at module level: ``af graph`` and the validation run
without ROS.
"""

from af_core.launcher.config import ConfigError
from af_core.launcher.console import Console
from af_core.launcher.graph import Graph, NodeSpec, build_graph, describe
from af_core.launcher.supervision import EXIT_STARTUP, run_graph

__all__ = ["EXIT_STARTUP", "ConfigError", "Console", "Graph", "NodeSpec", "build_graph", "describe", "run_graph"]
