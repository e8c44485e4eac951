"""A graph as data: the launcher's settings and the nodes' parameter sections, checked when it is made.

``af up`` makes one from its parameter file and options (:meth:`GraphDescription.from_file`), the experiment from a
profile and a stage (``af_experiment.experiment.graph_description``); :func:`af_core.launcher.build_graph` takes
either. The nodes still read a standard ROS 2 parameter file: the launcher writes the sections to one
(:meth:`GraphDescription.write`) when the graph starts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from af_core import names
from af_core.launcher import config


@dataclass(frozen=True)
class GraphDescription:
    """What a graph is. Made, it is valid: an unknown setting, node or parameter, or a value of the wrong type or
    outside its check, raises :class:`~af_core.launcher.config.ConfigError` naming it, before anything starts."""

    settings: Mapping[str, Any] = field(default_factory=dict)
    """The launcher's settings (:data:`~af_core.launcher.config.LAUNCHER_PARAMETERS`); the missing ones take their
    defaults, so that afterwards every one is there, in the table's types."""
    sections: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """The nodes' parameters by parameter-file key: a node name (``sim_node``, ``detector_m90``) or a wildcard
    (``/**``, ``/*``), as in a ROS 2 parameter file."""
    source: Path | None = field(default=None, compare=False)
    """The parameter file it was read from; None: made in code."""

    def __post_init__(self) -> None:
        sections = {str(key): dict(params) for key, params in self.sections.items()}
        config.validate_sections(sections)
        object.__setattr__(self, "sections", sections)
        object.__setattr__(self, "settings", config.launcher_settings(self.settings))

    @classmethod
    def from_file(cls, path: Path | None, options: Mapping[str, Any]) -> GraphDescription:
        """The graph of a parameter file (None: af_core's ``data/graph.yaml``) whose ``launcher`` section the
        ``options`` (``af up``'s, None: not given) override."""
        path = Path(path) if path else config.default_config_path()
        sections = config.load_config(path)
        settings: dict[str, Any] = {}
        for key in [key for key in sections if key.strip("/") == config.LAUNCHER_KEY]:
            settings.update(sections.pop(key))
        settings.update({name: value for name, value in options.items() if value is not None})
        return cls(settings, sections, path.resolve())

    def write(self, path: Path, namespace: str = names.ROOT) -> Path:
        """The node sections as a ROS 2 parameter file at ``path`` (what every node gets first). In a namespace
        other than the root the sections name the nodes' fully qualified names (``/robot1/sim_node``,
        ``/robot1/*``), as ROS matches a parameter file's sections against them (``/**`` and ``**/name`` match
        as they are)."""
        import yaml

        def placed(key: str) -> str:
            if namespace == names.ROOT or key.strip("/").startswith("**"):
                return key
            return names.resolve(key.strip("/"), namespace)

        path.parent.mkdir(parents=True, exist_ok=True)
        body = {placed(key): {"ros__parameters": params} for key, params in self.sections.items()}
        path.write_text(yaml.safe_dump(body, sort_keys=False))
        return path
