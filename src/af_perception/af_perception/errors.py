"""Perception error tables like the thesis's tables 1-6: per viewpoint and action, for the gripper and the object,
mean and standard deviation of the 3D distance (cm) between depth-based and simulator positions over the visible
samples, and the fraction of samples not visible (which the thesis hid behind a 5 m or origin placeholder)."""

from __future__ import annotations

import csv
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from af_core.topics import REPORT_AXIS_DEG, canonical_viewpoint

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

    def markdown(self) -> str:
        """One table per (object, target): rows = report axis -180..180, columns = actions."""
        blocks = []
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

    def write(self, directory: Path) -> list[Path]:
        """``perception_errors.md`` and ``perception_errors.csv`` in ``directory``; returns their paths."""
        directory.mkdir(parents=True, exist_ok=True)
        md, table = directory / "perception_errors.md", directory / "perception_errors.csv"
        md.write_text(self.markdown())
        with table.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["object", "target", "action", "viewpoint_deg", "mean_cm", "std_cm", "unseen", "samples"])
            for object_type, target, action in self.keys():
                for axis in REPORT_AXIS_DEG[1:]:
                    mean, std, unseen, total = self.cell((object_type, target, action, canonical_viewpoint(axis)))
                    writer.writerow([object_type, target, action, axis, f"{mean:.4f}", f"{std:.4f}", f"{unseen:.4f}",
                                     total])  # fmt: skip
        return [md, table]
