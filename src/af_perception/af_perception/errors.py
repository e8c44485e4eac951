"""Perception error tables like the thesis's tables 1-6: per viewpoint and action, for the gripper and the object,
mean and standard deviation of the 3D distance (cm) between depth-based and simulator positions over the visible
samples, and the fraction of samples not visible (which the thesis hid behind a 5 m or origin placeholder; the
``thesis`` detector's origin placeholder counts as not visible here too)."""

from __future__ import annotations

import csv
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from af_core.topics import REPORT_AXIS_DEG, canonical_viewpoint
from af_core.trial_events import END
from af_perception.geometry import ObserverGeometry

TARGETS = ("hand", "object")


@dataclass
class ErrorTable:
    """Distances (m) collected per (object type, target, action, viewpoint) and unseen-sample counts."""

    distances: dict[tuple[str, str, str, int], list[float]] = field(default_factory=lambda: defaultdict(list))
    unseen: dict[tuple[str, str, str, int], int] = field(default_factory=lambda: defaultdict(int))

    def add(self, object_type: str, action: str, perception: dict) -> None:
        """Add one trial's :func:`~af_perception.pipeline.perceive_trial` result."""
        for vp, view in perception.items():
            for target in TARGETS:
                key = (object_type, target, action, vp)
                errors = view.errors(target)
                self.distances[key].extend(errors[np.isfinite(errors)].tolist())
                self.unseen[key] += int(np.count_nonzero(~np.isfinite(errors)))

    def cell(self, key) -> tuple[float, float, float, int]:
        """(mean cm, std cm, fraction unseen, samples) of one cell; NaN statistics when nothing was seen."""
        values = np.asarray(self.distances.get(key, []), dtype=float) * 100
        total = len(values) + self.unseen.get(key, 0)
        mean = float(values.mean()) if len(values) else float("nan")
        std = float(values.std()) if len(values) else float("nan")
        return mean, std, (self.unseen.get(key, 0) / total if total else float("nan")), total

    def keys(self):
        return sorted({k[:3] for k in self.distances} | {k[:3] for k in self.unseen})

    def to_dict(self) -> dict[str, dict[str, dict[str, dict[str, list]]]]:
        """``{object: {target: {action: {"mean", "std", "unseen", "samples": [13]}}}}`` on ``REPORT_AXIS_DEG``
        (cm; ``None`` where nothing was seen); ``target`` is "gripper" or "object"."""
        out: dict = {}
        for object_type, target, action in self.keys():
            columns = {"mean": [], "std": [], "unseen": [], "samples": []}
            for axis in REPORT_AXIS_DEG:
                *statistics, samples = self.cell((object_type, target, action, canonical_viewpoint(axis)))
                for name, value in zip(("mean", "std", "unseen"), statistics, strict=True):
                    columns[name].append(round(value, 4) if np.isfinite(value) else None)
                columns["samples"].append(samples)
            name = "gripper" if target == "hand" else "object"
            out.setdefault(object_type, {}).setdefault(name, {})[action] = columns
        return out

    def markdown(self, caption: str = "") -> str:
        """One table per (object, target): rows = report axis -180..180, columns = actions; ``caption`` first."""
        blocks = [caption] if caption else []
        groups = sorted({(o, t) for o, t, _ in self.keys()})
        for object_type, target in groups:
            actions = sorted({a for o, t, a in self.keys() if (o, t) == (object_type, target)})
            name = "gripper" if target == "hand" else object_type.replace("_", " ")
            lines = [
                f"### {name} ({object_type} trials): mean ± std of the 3D error, cm (unseen fraction)",
                "",
                "| viewpoint | " + " | ".join(actions) + " |",
                "|---:|" + "---:|" * len(actions),
            ]
            for axis in REPORT_AXIS_DEG:
                cells = []
                for action in actions:
                    mean, std, unseen, total = self.cell((object_type, target, action, canonical_viewpoint(axis)))
                    cells.append("-" if total == 0 else f"{mean:.2f} ± {std:.2f} ({unseen:.2f})")
                lines.append(f"| {axis}° | " + " | ".join(cells) + " |")
            blocks.append("\n".join(lines))
        return "\n\n".join(blocks) + "\n"

    def write(self, directory: Path, caption: str = "") -> list[Path]:
        """``perception_errors.md`` (``caption`` first) and ``perception_errors.csv`` in ``directory``; returns
        their paths."""
        directory.mkdir(parents=True, exist_ok=True)
        md, table = directory / "perception_errors.md", directory / "perception_errors.csv"
        md.write_text(self.markdown(caption))
        with table.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["object", "target", "action", "viewpoint_deg", "mean_cm", "std_cm", "unseen", "samples"])
            for object_type, target, action in self.keys():
                for axis in REPORT_AXIS_DEG[1:]:
                    mean, std, unseen, total = self.cell((object_type, target, action, canonical_viewpoint(axis)))
                    writer.writerow([object_type, target, action, axis, f"{mean:.4f}", f"{std:.4f}", f"{unseen:.4f}",
                                     total])  # fmt: skip
        return [md, table]


def table_from_messages(
    world_states: Iterable[Any], detections: Iterable[Any], trial_events: Iterable[Any], geometry: ObserverGeometry
) -> ErrorTable:
    """The error table of a recorded run: each depth ``af_msgs/Detection`` against the simulator positions of the
    ``WorldState`` with the same trial and tick (several runs count ticks from 1 each), in that observer's frame;
    action and object from the trials' END events.

    Detections of the sim source, of ticks no world state has, or of trials without an END event are skipped. A
    position at the observer frame's origin is the thesis detector's placeholder: not visible.
    """
    truth = {(int(s.trial_id), int(s.tick)): s for s in world_states}
    trials = {int(e.trial_id): (e.object_type, e.action) for e in trial_events if int(e.event) == END}
    table = ErrorTable()
    for msg in detections:
        state, trial = truth.get((int(msg.trial_id), int(msg.tick))), trials.get(int(msg.trial_id))
        if msg.source != "depth" or state is None or trial is None:
            continue
        world = np.array([[p.x, p.y, p.z] for p in (state.gripper_pose.position, state.object_pose.position)])
        seen = geometry.world_to_observer(world, int(msg.viewpoint_deg))
        for target, point, visible, expected in zip(
            TARGETS, (msg.hand, msg.object), (msg.hand_visible, msg.object_visible), seen, strict=True
        ):
            key = (trial[0], target, trial[1], canonical_viewpoint(int(msg.viewpoint_deg)))
            position = np.array([point.x, point.y, point.z])
            if visible and np.isfinite(position).all() and position.any():
                table.distances[key].append(float(np.linalg.norm(position - expected)))
            else:
                table.unseen[key] += 1
    return table
