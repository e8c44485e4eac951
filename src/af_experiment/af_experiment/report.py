"""The experiment's results file and report: what ``af experiment`` writes after its stages.

``results.json`` gathers every model's evaluation (``af eval``'s structure, one entry of ``runs`` per study,
setting, source and frame) and the depth-perception errors measured on the test bags; ``report.md`` (and
``report.html``, one self-contained file with its figures embedded) show the headline table, the comparison with
the thesis, where a viewpoint falls short and why, the thesis-style figures with a note where their error lines
have gaps, the perception error tables, sample trajectories and one annotated camera frame per viewpoint.
Everything is computed from the files of the run: ``af report`` writes it again from ``results.json`` and the bags.
"""

from __future__ import annotations

import base64
import json
import mimetypes
import re
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from af_core import topics
from af_core.files import write_atomic
from af_core.trial_events import END
from af_experiment.experiment import (
    DEPTH_MODES,
    DEPTH_SOURCES,
    Experiment,
    ModelStage,
    Study,
    perception_of,
    window_source,
)

TARGETS = {"sim": 0.98, "depth": 0.95}
"""The AF accuracy every viewpoint, action and object must reach (the quick profile's acceptance figures), by the
windows' source (both perception modes of depth data: 0.95)."""

THESIS = {
    ("af", "sim"): "100 % at every viewpoint (5.1.2; 6.1.1, figure 26)",
    ("ef", "sim"): "100 % at 0 deg, a bell-shaped fall, near 0 opposite for most actions (5.1.2; 6.1.1, figure 19)",
    ("af", "depth"): "high; drops at -30 and 60 deg for the sphere and the horizontal cylinder (6.2, figure 22)",
    ("ef", "depth"): "bell-shaped as with simulator data; push no longer flat; a dip at -30 deg (6.2, figure 21)",
}
"""What the thesis's text states for each frame and source; its figures hold the curves, its text few numbers."""


def _mean(values: list[float | None]) -> float | None:
    kept = [v for v in values if v is not None]
    return float(np.mean(kept)) if kept else None


ALL_TRIALS, MADE = "accuracy_all_trials", "accuracy"
"""The two forms of accuracy: over every test trial (a window not made counts as a miss), over the windows made."""
COUNTS = {ALL_TRIALS: "n_trials", MADE: "n_samples"}


def _metric(run: dict[str, Any], metric: str) -> str:
    """``metric``, or the windows-made accuracy for a run written before the all-trials form existed."""
    return metric if metric in run else MADE


def per_viewpoint_accuracy(run: dict[str, Any], metric: str = MADE) -> list[float | None]:
    """Accuracy ``metric`` per report viewpoint (13), averaged over the run's objects and actions that have a value."""
    metric = _metric(run, metric)
    cells = [run[metric][o][a]["mean"] for o in run["objects"] for a in run["actions"]]
    return [_mean([cell[i] for cell in cells]) for i in range(len(topics.REPORT_AXIS_DEG))]


def per_viewpoint_count(run: dict[str, Any], metric: str = MADE) -> list[int] | None:
    """The trials (``accuracy_all_trials``) or windows (``accuracy``) per report viewpoint (13) summed over the
    run's objects and actions; None for a run without counts."""
    count = COUNTS[_metric(run, metric)]
    if count not in run:
        return None
    cells = [run[count][o][a] for o in run["objects"] for a in run["actions"]]
    return [sum(cell[i] for cell in cells) for i in range(len(topics.REPORT_AXIS_DEG))]


def observed(run: dict[str, Any], metric: str = MADE) -> list[int]:
    """Indices of the report axis with data for accuracy ``metric``, -180 left out (the same observer as 180):
    over all trials, also a viewpoint that watched trials but made no window."""
    views = per_viewpoint_accuracy(run, metric)
    return [i for i, v in enumerate(topics.REPORT_AXIS_DEG) if v != -180 and views[i] is not None]


def accuracy_figures(run: dict[str, Any], metric: str) -> dict[str, tuple[float | None, int | None]]:
    """``min``, ``mean``, ``at_0`` and ``at_180`` over viewpoints of accuracy ``metric``, each with the trials or
    windows it rests on (None without counts)."""
    views, counts = per_viewpoint_accuracy(run, metric), per_viewpoint_count(run, metric)
    seen = observed(run, metric)

    def at(i: int) -> tuple[float | None, int | None]:
        return views[i], None if counts is None else counts[i]

    lowest = min(seen, key=lambda i: views[i] if views[i] is not None else np.inf) if seen else None
    return {
        "min": at(lowest) if lowest is not None else (None, None),
        "mean": (_mean([views[i] for i in seen]), None if counts is None else sum(counts[i] for i in seen)),
        "at_0": at(topics.REPORT_AXIS_DEG.index(0)),
        "at_180": at(topics.REPORT_AXIS_DEG.index(180)),
    }


def headline(run: dict[str, Any]) -> dict[str, Any]:
    """Minimum and mean over viewpoints of the per-viewpoint accuracy over the windows made, accuracy at 0 and
    180 degrees, the worst single cell (object, action, viewpoint), ``windows``, the test windows the accuracies
    come from, and ``trials``, the test trials the observers watched (every observer once; None for a run
    without counts); ``all_trials`` and ``made``: :func:`accuracy_figures` of both forms of accuracy."""
    made, every = accuracy_figures(run, MADE), accuracy_figures(run, ALL_TRIALS)
    worst = None
    for obj in run["objects"]:
        for action in run["actions"]:
            means = run["accuracy"][obj][action]["mean"]
            for i in observed(run):
                if means[i] is not None and (worst is None or means[i] < worst[0]):
                    worst = (means[i], obj, action, topics.REPORT_AXIS_DEG[i])
    return {
        **{key: value[0] for key, value in made.items()},
        "worst": worst,
        "windows": made["mean"][1],
        "trials": every["mean"][1] if "n_trials" in run else None,
        "all_trials": every,
        "made": made,
    }


def interval_text(value: float | None, n: int | None, digits: int = 3) -> str:
    """``value (lower-upper, n)``: a proportion with its 95 % Wilson interval over the ``n`` trials or windows
    it rests on (the value alone when ``n`` is unknown)."""
    from af_predictor.evaluate import wilson_interval

    if value is None:
        return "-"
    bounds = wilson_interval(value, n) if n else None
    if bounds is None:
        return f"{value:.{digits}f}"
    return f"{value:.{digits}f} ({bounds[0]:.2f}-{bounds[1]:.2f}, {n})"


def window_deviations(windows: Iterable[Any], trial_events: Iterable[Any]) -> dict[tuple[str, str, int], dict]:
    """How far each depth AF window lies from the simulator's AF window of the same trial and observer, by
    (object, action, report-axis viewpoint): ``error_cm`` the largest coordinate difference per window,
    ``shifted`` the windows whose vicinity entry is another sample than the simulator's, ``turn_deg`` the largest
    angle between the two windows' x axes. ``windows`` are af_msgs FrameWindow messages, ``trial_events``
    TrialEvent messages (the END events name the action)."""
    actions = {int(e.trial_id): e.action for e in trial_events if e.event == END}
    af = {(int(w.trial_id), int(w.viewpoint_deg), w.source): w for w in windows if w.frame_kind == "af"}
    found: dict[tuple[str, str, int], dict] = {}
    for (trial_id, viewpoint, source), depth in af.items():
        sim = af.get((trial_id, viewpoint, "sim"))
        if source != "depth" or sim is None or trial_id not in actions:
            continue
        points = [np.array([[p.x, p.y, p.z] for p in w.hand]) for w in (depth, sim)]
        headings = [np.arctan2(w.x_axis.y, w.x_axis.x) for w in (depth, sim)]
        turn = abs((np.degrees(headings[0] - headings[1]) + 180.0) % 360.0 - 180.0)
        key = (depth.object_type, actions[trial_id], topics.canonical_viewpoint(viewpoint))
        cell = found.setdefault(key, {"error_cm": [], "shifted": 0, "turn_deg": 0.0})
        cell["error_cm"].append(100.0 * float(np.abs(points[0] - points[1]).max()))
        cell["shifted"] += int(depth.entry_index != sim.entry_index)
        cell["turn_deg"] = max(cell["turn_deg"], float(turn))
    return found


def _seeds(run: dict[str, Any]) -> str:
    n = len(run.get("seeds", []))
    return f"{n} seed" if n == 1 else f"{n} seeds"


def _cell_text(run: dict[str, Any], metric: str, obj: str, action: str, i: int) -> str:
    """One cell's accuracy ``metric`` at report index ``i`` with its interval and count (:func:`interval_text`)."""
    counts = run.get(COUNTS[metric], {}).get(obj, {}).get(action)
    return interval_text(run[metric][obj][action]["mean"][i], counts[i] if counts else None, 2)


def shortfalls(
    run: dict[str, Any], perception: dict[str, Any] | None, deviations: dict[tuple[str, str, int], dict] | None = None
) -> list[str]:
    """One line per AF cell whose accuracy over all test trials is below its target, with both forms of the
    accuracy (each with its 95 % Wilson interval and the trials or windows it rests on) and the seeds, the
    depth-perception figures of that object, action and viewpoint (the usual reason) and, from
    :func:`window_deviations`, how far its depth windows lie from the simulator's; empty for EF runs and when
    every cell reaches the target."""
    if run["frame"] != "af":
        return []
    depth = window_source(run["source"]) == "depth"
    target = TARGETS[window_source(run["source"])]
    metric = _metric(run, ALL_TRIALS)
    seeds = f", {_seeds(run)}" if run.get("seeds") else ""
    lines = []
    for obj in run["objects"]:
        for action in run["actions"]:
            means = run[metric][obj][action]["mean"]
            for i in observed(run, metric):
                if means[i] is None or means[i] >= target:
                    continue
                viewpoint = topics.REPORT_AXIS_DEG[i]
                line = f"{obj} {action} at {viewpoint} deg: {_cell_text(run, metric, obj, action, i)}"
                if metric == ALL_TRIALS:
                    line += f" over all trials, {_cell_text(run, MADE, obj, action, i)} over the windows made"
                line += f"{seeds} (target {target:.2f})"
                cells = (perception or {}).get(obj, {})
                why = []
                for name in ("gripper", "object"):
                    cell = cells.get(name, {}).get(action)
                    if cell and cell["samples"][i]:
                        error = "-" if cell["mean"][i] is None else f"{cell['mean'][i]:.1f} cm"
                        why.append(f"{name} error {error}, unseen {cell['unseen'][i]:.0%}")
                if depth and why:
                    line += "; depth perception there: " + "; ".join(why)
                window = (deviations or {}).get((obj, action, topics.canonical_viewpoint(viewpoint)))
                if depth and window:
                    errors = window["error_cm"]
                    line += (
                        f"; its {len(errors)} depth windows lie {np.median(errors):.1f} cm (median; largest "
                        f"{max(errors):.1f}) from the simulator's, {window['shifted']} entering the 20 cm vicinity a "
                        f"sample off, x axis turned by up to {window['turn_deg']:.0f} deg"
                    )
                lines.append(line)
    return lines


def _table(rows: list[list[str]], header: list[str], align: str) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "|".join(align) + "|"] + ["| " + " | ".join(r) + " |" for r in rows]


def headline_table(runs: list[dict[str, Any]]) -> list[str]:
    """The headline as a markdown table, led by the accuracy over all test trials (a window not made counts as
    not recognised), then over the windows made. Every figure carries its 95 % Wilson interval and the trials or
    windows it rests on; ``windows`` also as a share of the trials (the coverage), ``seeds`` the ensemble's."""
    rows = []
    for run in runs:
        h = headline(run)
        worst = h["worst"]
        cell = "-" if worst is None else f"{worst[0]:.2f} ({worst[1]}, {worst[2]}, {worst[3]} deg)"
        windows = "-" if h["windows"] is None else str(h["windows"])
        if h["windows"] is not None and h["trials"]:
            windows += f" ({100 * h['windows'] / h['trials']:.0f} %)"
        every = [interval_text(*h["all_trials"][key]) for key in ("min", "mean")] if "n_trials" in run else ["-"] * 2
        rows.append(
            [
                f"{run['study']}-{run['setting']}",
                run["frame"].upper(),
                run["source"],
                run.get("perception", "-"),
                run.get("sensor", "-"),
                *every,
                *[interval_text(*h["made"][key]) for key in ("min", "mean", "at_0", "at_180")],
                cell,
                windows,
                "-" if h["trials"] is None else str(h["trials"]),
                str(len(run["seeds"])) if run.get("seeds") else "-",
            ]
        )
    header = [
        "study", "frame", "source", "perception", "sensor", "all trials: min over viewpoints", "all trials: mean",
        "min over viewpoints", "mean", "at 0 deg", "at 180 deg", "worst cell", "windows", "trials", "seeds",
    ]  # fmt: skip
    align = ["---"] * 5 + ["---:"] * 6 + ["---"] + ["---:"] * 3
    return _table(rows, header, align)


HEADLINE_NOTE = (
    "Each accuracy is the mean over the seeds, averaged over actions and objects per viewpoint, with in brackets "
    "its 95 % Wilson interval and the trials (all-trials columns) or windows (the others) it rests on; the seeds "
    "share those trials, so the interval counts each trial once. `all trials` counts every test trial an observer "
    "watched, a trial whose window could not be made as not recognised; the other columns count only the windows "
    "made; `windows` in brackets: the coverage, the share of the trials with a window."
)


def thesis_table(runs: list[dict[str, Any]]) -> list[str]:
    rows = []
    for run in runs:
        baseline = "not in the thesis: a baseline (docs/predictor.md)"
        text = THESIS.get((run["frame"], window_source(run["source"])), baseline)
        h = headline(run)["all_trials"] if "n_trials" in run else headline(run)["made"]
        form = "all trials" if "n_trials" in run else "windows made"
        ours = f"{form}: " + ", ".join(
            f"{name} {interval_text(*h[key], 2)}"
            for name, key in (("min", "min"), ("mean", "mean"), ("0 deg", "at_0"), ("180 deg", "at_180"))
        )
        ours += f"; {_seeds(run)}"
        rows.append([f"{run['study']}-{run['setting']}", run["frame"].upper(), run["source"], text, ours])
    return _table(rows, ["study", "frame", "source", "thesis (text)", "this run"], ["---"] * 5)


def frames_table(runs: list[dict[str, Any]]) -> list[str]:
    """Frame kind x (min, mean, 0 deg, 180 deg) of the accuracy over all test trials (over the windows made for
    runs without trial counts), a column group per source, a row per study and frame kind in the runs' order."""
    sources = list(dict.fromkeys(run["source"] for run in runs))
    rows: dict[tuple[str, str], dict[str, list[str]]] = {}
    for run in runs:
        h = headline(run)["all_trials"] if "n_trials" in run else headline(run)["made"]
        cells = [interval_text(*h[key], 2) for key in ("min", "mean", "at_0", "at_180")]
        rows.setdefault((f"{run['study']}-{run['setting']}", run["frame"]), {})[run["source"]] = cells
    header = ["study", "frame"] + [
        f"{source}: {name}" for source in sources for name in ("min", "mean", "0 deg", "180 deg")
    ]
    body = [
        [study, frame] + [c for s in sources for c in cells.get(s, ["-"] * 4)] for (study, frame), cells in rows.items()
    ]
    return _table(body, header, ["---"] * 2 + ["---:"] * 4 * len(sources))


def calibration_table(runs: list[dict[str, Any]]) -> list[str]:
    """Per run with calibration figures: the ensemble's accuracy and mean confidence over all test windows, the
    expected calibration error over all of them and at 0 and 180 deg, and the AUROC of the out-of-range flag,
    of 1 - probability and of the members' disagreement as detectors of wrong predictions."""
    rows = []
    index = {v: topics.REPORT_AXIS_DEG.index(v) for v in (0, 180)}
    for run in runs:
        if "calibration" not in run:
            continue
        calibration, flag = run["calibration"], run["out_of_range"]

        def ece(group: dict[str, Any] | None) -> str:
            return "-" if group is None or group["ece"] is None else f"{group['ece']:.3f}"

        def area(value: float | None) -> str:
            return "-" if value is None else f"{value:.2f}"

        whole = calibration["all"]
        rows.append(
            [
                f"{run['study']}-{run['setting']}",
                run["frame"],
                run["source"],
                f"{whole['accuracy']:.3f}" if whole["accuracy"] is not None else "-",
                f"{whole['confidence']:.3f}" if whole["confidence"] is not None else "-",
                ece(whole),
                ece(calibration["viewpoints"][index[0]]),
                ece(calibration["viewpoints"][index[180]]),
                f"{flag['flagged']} / {flag['wrong']} / {flag['windows']}",
                area(flag["auroc_flag"]),
                area(flag["auroc_probability"]),
                area(flag["auroc_disagreement"]),
            ]
        )
    header = [
        "study", "frame", "source", "ensemble accuracy", "mean confidence", "ECE", "ECE 0 deg", "ECE 180 deg",
        "flagged / wrong / windows", "AUROC flag", "AUROC 1 - probability", "AUROC disagreement",
    ]  # fmt: skip
    return _table(rows, header, ["---"] * 3 + ["---:"] * 9)


@dataclass(frozen=True)
class StudyBags:
    """A study's test bags, read once in :func:`write_report`: the messages every report section takes from them
    (world states, trial events, detections and windows of every bag; the first bag's own world states and trial
    events for its trajectories and camera frame). A perception mode with bags of its own (``--perception both``)
    has a second one."""

    states: list[Any]
    events: list[Any]
    detections: list[Any]
    windows: list[Any]
    first_states: list[Any]
    first_events: list[Any]

    @classmethod
    def load(cls, bags: list[Path]) -> StudyBags:
        """Read ``bags`` (the first one first) once."""
        from af_bag.reader import read_messages
        from af_predictor.sources import WINDOW_TOPICS

        wanted = [topics.WORLD_STATE, topics.TRIAL_EVENTS, f"{topics.NAMESPACE}/observer_*/detections", WINDOW_TOPICS]
        loaded = cls([], [], [], [], [], [])
        for index, bag in enumerate(bags):
            for topic, msg, _ in read_messages(bag, wanted):
                if topic == topics.WORLD_STATE:
                    loaded.states.append(msg)
                    if index == 0:
                        loaded.first_states.append(msg)
                elif topic == topics.TRIAL_EVENTS:
                    loaded.events.append(msg)
                    if index == 0:
                        loaded.first_events.append(msg)
                else:
                    (loaded.detections if topic.endswith("/detections") else loaded.windows).append(msg)
        return loaded

    def trials(self) -> list[dict[str, Any]]:
        """Hand trajectories (world frame) of the first bag's trials with their action, object and initial object
        position."""
        hands: dict[int, list[list[float]]] = defaultdict(list)
        for msg in self.first_states:
            if msg.trial_id:
                p = msg.gripper_pose.position
                hands[int(msg.trial_id)].append([p.x, p.y, p.z])
        ends = {int(msg.trial_id): msg for msg in self.first_events if msg.event == END}
        trials = []
        for trial_id in sorted(set(hands) & set(ends)):
            end, p = ends[trial_id], ends[trial_id].object_initial_pose.position
            trials.append(
                {
                    "action": end.action,
                    "object": end.object_type,
                    "hand": hands[trial_id],
                    "object_initial": [p.x, p.y, p.z],
                }
            )
        return trials


SEQUENCE_VIEWPOINTS = (0, 90)
"""The viewpoints of the sample action sequences (thesis figures 28-31: the actor's and 90 degrees)."""
SEQUENCE_OBJECT = "vertical_cylinder"
"""The object of the sample sequences where the study has it (the thesis's figures 28-31 show it)."""


def sequences(
    bags: StudyBags, viewpoints: tuple[int, ...] = SEQUENCE_VIEWPOINTS, source: str = "sim"
) -> list[dict[str, Any]]:
    """One sample trial per action (the first of :data:`SEQUENCE_OBJECT`, else the first) as the observers at
    ``viewpoints`` saw it, for :func:`af_experiment.figures.sequence_figure`: the gripper and object positions
    of every tick the ``source`` detections of each observer hold, in its egocentric frame, and its EF window
    in the same frame (None where it made none). Viewpoints the bags lack are left out."""
    ticks: dict[tuple[int, int], list[tuple[int, list[float], list[float]]]] = defaultdict(list)
    windows: dict[tuple[int, int], np.ndarray] = {}
    ends = {int(msg.trial_id): (msg.action, msg.object_type) for msg in bags.events if msg.event == END}
    for msg in bags.windows:
        if msg.source == source and msg.trial_id and msg.frame_kind == "ef" and msg.viewpoint_deg in viewpoints:
            axes = np.array([[a.x, a.y, a.z] for a in (msg.x_axis, msg.y_axis, msg.z_axis)])
            hand = np.array([[h.x, h.y, h.z] for h in msg.hand])
            origin = np.array([msg.origin.x, msg.origin.y, msg.origin.z])
            windows[(int(msg.trial_id), int(msg.viewpoint_deg))] = origin + hand @ axes
    for msg in bags.detections:
        if msg.source != source or not msg.trial_id or msg.viewpoint_deg not in viewpoints:
            continue
        if msg.hand_visible and msg.object_visible:
            hand, obj = [msg.hand.x, msg.hand.y, msg.hand.z], [msg.object.x, msg.object.y, msg.object.z]
            ticks[(int(msg.trial_id), int(msg.viewpoint_deg))].append((int(msg.tick), hand, obj))
    chosen: dict[str, int] = {}
    for trial_id in sorted(ends, key=lambda t: (ends[t][1] != SEQUENCE_OBJECT, t)):
        if any((trial_id, v) in ticks for v in viewpoints):
            chosen.setdefault(ends[trial_id][0], trial_id)
    found = []
    for action, trial_id in chosen.items():
        views = {}
        for v in viewpoints:
            rows = sorted(ticks.get((trial_id, v), []))
            if rows:
                views[v] = {
                    "hand": np.array([r[1] for r in rows]),
                    "object": np.array([r[2] for r in rows]),
                    "window": windows.get((trial_id, v)),
                }
        found.append({"action": action, "object": ends[trial_id][1], "trial_id": trial_id, "views": views})
    return found


def sequence_lines(bags: StudyBags, out: Path, prefix: str = "sequences") -> list[str]:
    """The report's sample action sequences (thesis figures 28-31) of the test ``bags``, one figure per action
    written as ``figures/<prefix>_<action>.png`` under ``out``; empty where the bags hold no detections of
    :data:`SEQUENCE_VIEWPOINTS`."""
    from af_experiment.figures import plot_sequence

    found = sequences(bags)
    if not found:
        return []
    lines = [
        "### Sample action sequences (like thesis figures 28-31)",
        "",
        "One test trial per action as the actor (0 deg) and the observer at 90 deg saw it (simulator-source "
        "detections, each in its own egocentric frame; circles: the EF window the network is given).",
        "",
    ]
    (out / "figures").mkdir(parents=True, exist_ok=True)
    for sequence in found:
        figure = plot_sequence(sequence, out / "figures" / f"{prefix}_{sequence['action']}.png")
        lines += [f"![{sequence['action']}]({figure.relative_to(out)})", ""]
    return lines


def perception_table(bags: StudyBags, study: Study):
    """The depth-perception error table of the test bags (:func:`af_perception.errors.table_from_messages`)."""
    from af_perception.errors import table_from_messages
    from af_perception.scene import SimScene

    with SimScene(study.study, study.node_setting) as scene:  # the graph's observer frames
        return table_from_messages(bags.states, bags.detections, bags.events, scene.geometry)


def camera_frames(bags: StudyBags, study: Study, viewpoints: list[int], hand_model: bool, path: Path) -> Path | None:
    """Render one recorded world state of the first test bag (its first trial, 40 % of the way through) from every
    viewpoint with the camera node's renderer and draw the detector's blobs and estimates on it (thesis figure
    25)."""
    from af_experiment.figures import plot_camera_frames
    from af_perception.overlay import annotated_views
    from af_perception.scene import SimScene

    states = [m for m in bags.first_states if m.trial_id]
    if not states:
        return None
    first = [s for s in states if s.trial_id == states[0].trial_id]
    state = first[int(0.4 * (len(first) - 1))]
    p, q = state.object_pose.position, state.object_pose.orientation
    g = state.gripper_pose.position
    with SimScene(study.study, study.node_setting) as scene:
        views = annotated_views(
            scene,
            list(state.joint_names),
            list(state.joint_positions),
            state.object_type,
            (np.array([p.x, p.y, p.z]), np.array([q.x, q.y, q.z, q.w])),
            np.array([g.x, g.y, g.z]),
            viewpoints,
            hand_model=hand_model,
        )
    title = (
        f"trial {state.trial_id} ({state.object_type}), tick {state.tick}: yellow = object blobs, cyan = gripper "
        "blobs; dot = depth estimate, ring = simulator position"
    )
    return plot_camera_frames(views, path, title)


def collect_runs(experiment: Experiment) -> list[dict[str, Any]]:
    """The evaluations of every finished model stage, with where they came from."""
    runs = []
    for stage in experiment.plan.models:
        results = experiment.evaluation(stage) / "results.json"
        if not results.is_file():
            continue
        run = json.loads(results.read_text())
        run["setting"] = stage.study.setting
        run["source"] = stage.source  # the run key: af eval names the windows' source (depth for both modes)
        run["perception"], run["sensor"] = perception_of(stage.source, experiment.profile.sensor)
        run["model"] = str(experiment.model(stage).relative_to(experiment.out))
        run["train_bags"] = [f"bags/{name}" for name in stage.train_bags]
        run["test_bags"] = [f"bags/{name}" for name in stage.test_bags]
        runs.append(run)
    return runs


def _test_bags(experiment: Experiment, study: Study, source: str | None = None) -> list[Path]:
    """The test bags of ``study``'s runs of ``source`` (a run key; None: its first run's)."""
    stage: ModelStage = next(s for s in experiment.plan.models if s.study == study and source in (None, s.source))
    return [experiment.bag(name) for name in stage.test_bags]


def perception_key(study: str, source: str) -> str:
    """The key of a study's depth-perception errors in results.json's ``perception_error_cm``: the study for the
    model detector's (``depth``), ``<study>/<source>`` for the other modes' (``multi-fixed/depth-thesis``)."""
    return study if source == DEPTH_SOURCES["model"] else f"{study}/{source}"


def missing_bags(experiment: Experiment) -> list[Path]:
    """The test bags of the plan that are not complete rosbag2 directories (their report sections are left out)."""
    bags = [
        bag
        for study in experiment.profile.studies
        for source in experiment.sources
        for bag in _test_bags(experiment, study, source)
    ]
    bags = list(dict.fromkeys(bags))
    return [bag for bag in bags if not (bag / "metadata.yaml").is_file()]


def rmse_gaps(run: dict[str, Any]) -> list[str]:
    """Where the error lines of ``run``'s figure have gaps although windows were scored (no seed recognised any
    window of that cell, so it has no error): one ``object action: viewpoints`` entry per cell with gaps."""
    from af_predictor.plots import gaps

    found = []
    for obj in run["objects"]:
        for action in run["actions"]:
            missing = [v for v in gaps(run, "angle_rmse_deg", obj, action) if v != -180]  # 180's observer
            if missing:
                found.append(f"{obj} {action} at {', '.join(map(str, missing))} deg")
    return found


def _figure_lines(run: dict[str, Any]) -> list[str]:
    lines = [f"![{run['frame'].upper()}, {run['source']} data]({run['figure']})", ""]
    found = rmse_gaps(run)
    if found:
        lines += [
            f"Gaps in the angle and effect RMSE lines of {run['frame'].upper()} with {run['source']} data (x on the "
            "axis): no seed recognised any test window there, so there is no error to show: " + "; ".join(found) + ".",
            "",
        ]
    return lines


EFFECT_TARGET_TEXT = {
    "perception": "the first and last perceived object positions (thesis 6.2.3)",
    "simulator": "the simulator's initial and final object poses",
}


def effect_targets_line(runs: list[dict[str, Any]]) -> str:
    """Which effect targets each source's runs were trained and scored on (runs written before the choice
    existed: the simulator's)."""
    used: dict[str, set[str]] = defaultdict(set)
    for run in runs:
        used[run["source"]].add(run.get("effect_targets", "simulator"))
    parts = [f"{source} data: " + " and ".join(EFFECT_TARGET_TEXT[t] for t in sorted(used[source])) for source in used]
    return "Effect targets: " + "; ".join(parts) + "."


CALIBRATION_NOTE = (
    "Per test window the ensemble's probability of the action it predicts (the members' action scores clipped "
    "to [0, 1] and normalised, averaged over the members) against whether the prediction is right: the expected "
    "calibration error (ECE, 10 equal-width bins; 0 is calibrated) and the reliability diagrams below. The "
    "out-of-range flag (an input beyond the training range by more than 5 % of its span) and the ensemble's "
    "doubt as detectors of the wrong predictions: AUROC 0.5 is chance, 1 a perfect detector (- where every "
    "prediction is right or every one wrong)."
)


def perception_modes_lines(runs: list[dict[str, Any]], out: Path) -> list[str]:
    """The report's section on the depth perception modes (``af experiment --perception both``): per study the
    accuracy curves of every source side by side (:func:`af_experiment.figures.plot_perception_modes`), written
    under ``out``; empty unless a study has runs of both modes."""
    from af_experiment.figures import plot_perception_modes

    lines = []
    for study in dict.fromkeys(f"{run['study']}-{run['setting']}" for run in runs):
        mine = [run for run in runs if f"{run['study']}-{run['setting']}" == study]
        if not set(DEPTH_SOURCES.values()) <= {run["source"] for run in mine}:
            continue
        figure = plot_perception_modes(mine, out / "figures" / f"{study}-perception-modes.png")
        lines += [f"![{study}: perception modes side by side]({figure.relative_to(out)})", ""]
    if not lines:
        return []
    return [
        "## Perception modes side by side (accuracy over all test trials)",
        "",
        "The same test trials seen through the same cameras by both depth detectors: `depth`, the model detector "
        "(shape priors, the gripper model), and `depth-thesis`, the thesis's (the closest point of each colour "
        "blob on images down-sampled by 8, unseen samples replaced as the thesis did), beside the simulator's "
        "positions; a panel per frame and object, the last the mean over the objects.",
        "",
        *lines,
    ]


def calibration_lines(runs: list[dict[str, Any]], out: Path) -> list[str]:
    """The report's section on calibrated confidence, with its reliability figure written under ``out``; empty
    for runs evaluated before the figures existed."""
    from af_experiment.figures import plot_reliability

    scored = [run for run in runs if "calibration" in run]
    if not scored:
        return []
    figure = plot_reliability(scored, out / "figures" / "reliability.png")
    return [
        "## Calibrated confidence",
        "",
        CALIBRATION_NOTE,
        "",
        *calibration_table(scored),
        "",
        f"![reliability diagrams]({figure.relative_to(out)})",
        "",
    ]


def epoch_list(epochs: list[int]) -> str:
    """``100, 200, ..., 5000`` (all of them where there are at most three)."""
    shown = epochs if len(epochs) <= 3 else [*epochs[:2], "...", epochs[-1]]
    return ", ".join(map(str, shown))


RMSE_HEADER = ["study", "frame", "source", "windows", "seeds", "angle RMSE (deg)", "effect RMSE (cm)"]


def rmse_epochs_lines(runs: list[dict[str, Any]], out: Path) -> list[str]:
    """The report's test RMSE over the training epochs (thesis figure 13), its figure written as
    ``figures/rmse_epochs.png`` under ``out``: per run the RMSE after the last epoch; empty for runs trained
    without held-out windows."""
    from af_experiment.figures import plot_rmse_epochs
    from af_predictor.rmse_history import KEY, METRICS

    recorded = [run for run in runs if KEY in run]
    if not recorded:
        return []
    rows = []
    for run in recorded:
        history = run[KEY]
        cells = [f"{np.mean(history[key][-1]):.2f} ± {np.std(history[key][-1]):.2f}" for key in METRICS]
        counts = [str(history["windows"]), str(len(history[METRICS[0]][-1]))]
        rows.append([f"{run['study']}-{run['setting']}", run["frame"], run["source"], *counts, *cells])
    figure = plot_rmse_epochs(recorded, out / "figures" / "rmse_epochs.png")
    epochs = recorded[0][KEY]["epochs"]
    return [
        "## Test RMSE over the training epochs (like thesis figure 13)",
        "",
        "The angle and effect RMSE of each ensemble on the actor's view of the held-out test windows during "
        f"training, after epochs {epoch_list(epochs)} (over every held-out window, "
        "recognised or not; the table: mean ± std over the seeds after the last epoch).",
        "",
        *_table(rows, RMSE_HEADER, ["---"] * 3 + ["---:"] * 4),
        "",
        f"![test RMSE over the epochs]({figure.relative_to(out)})",
        "",
    ]


def early_lines(runs: list[dict[str, Any]], out: Path) -> list[str]:
    """The report's section on early recognition (runs trained with ``--early``), with its figure written under
    ``out``: per run the accuracy over all test windows after each number of samples, and at 0 and 180 deg."""
    from af_experiment.figures import plot_early

    scored = [run for run in runs if "early" in run]
    if not scored:
        return []
    samples = scored[0]["early"]["samples"]
    index = {v: topics.REPORT_AXIS_DEG.index(v) for v in (0, 180)}
    rows = []
    for run in scored:
        early = run["early"]
        cells = [f"{a:.3f}" for a in early["accuracy"]]
        for v in (0, 180):
            values = [per_view[index[v]] for per_view in early["viewpoints"]]
            cells.append(" / ".join("-" if a is None else f"{a:.2f}" for a in values))
        rows.append([f"{run['study']}-{run['setting']}", run["frame"], run["source"], *cells])
    counts = [f"{k} samples" if k > 1 else "1 sample" for k in samples]
    header = ["study", "frame", "source", *counts, "at 0 deg (1..5)", "at 180 deg (1..5)"]
    figure = plot_early(scored, out / "figures" / "early.png")
    return [
        "## Early recognition: accuracy against samples seen",
        "",
        "One ensemble per number of samples seen past the vicinity entry (the last column is the full window, the "
        "model itself), each trained on the training windows cut to their first samples: a prediction after k "
        "samples never depends on a later one. Accuracy over every test window made (mean over the seeds), from "
        "all viewpoints, and at 0 and 180 deg for 1..5 samples.",
        "",
        *_table(rows, header, ["---"] * 3 + ["---:"] * (len(samples) + 2)),
        "",
        f"![early recognition]({figure.relative_to(out)})",
        "",
        *early_contact_lines(scored, out),
    ]


def early_contact_lines(runs: list[dict[str, Any]], out: Path) -> list[str]:
    """The early-recognition section's part on the time before contact (``early.before_contact``, evaluated
    from bags with the sim's world states), with its figure written under ``out``; empty for runs without it."""
    from af_experiment.figures import plot_early_contact
    from af_predictor.contact import MOTION_THRESHOLD

    scored = [run for run in runs if "before_contact" in run["early"]]
    if not scored:
        return []
    samples = scored[0]["early"]["samples"]
    timing = {}  # one row per study and source: the frames share the windows' times (their entries)
    for run in scored:
        contact = run["early"]["before_contact"]
        cells = [
            "-" if median is None else f"{median:.2f} ({low:.2f} to {high:.2f})"
            for median, low, high in zip(contact["median_s"], contact["min_s"], contact["max_s"], strict=True)
        ]
        timing.setdefault((f"{run['study']}-{run['setting']}", run["source"]), [*cells, str(contact["windows"])])
    counts = [f"after {k} sample{'s' if k > 1 else ''}" for k in samples]
    bin_s = scored[0]["early"]["before_contact"]["bin_s"]
    lowers = sorted({lower for run in scored for lower in run["early"]["before_contact"]["lower_s"]}, reverse=True)
    rows = []
    for run in scored:
        contact = run["early"]["before_contact"]
        pairs = zip(contact["accuracy"], contact["predictions"], strict=True)
        found = dict(zip(contact["lower_s"], pairs, strict=True))
        cells = [f"{found[b][0]:.2f} ({found[b][1]})" if b in found else "-" for b in lowers]
        rows.append([f"{run['study']}-{run['setting']}", run["frame"], run["source"], *cells])
    figure = plot_early_contact(scored, out / "figures" / "early_time.png")
    return [
        "### Accuracy against time before contact",
        "",
        "Contact is the first sample at which the object has moved more than "
        f"{1000 * MOTION_THRESHOLD:.0f} mm (the touch lies within the sample period before it); the time before "
        "contact of a prediction after k samples is the contact's stamp minus the k-th window sample's (negative: "
        "the object already moved). Per study and source, median (min to max) over the test windows, seconds:",
        "",
        *_table(
            [[*key, *cells] for key, cells in timing.items()],
            ["study", "source", *counts, "windows"],
            ["---"] * 2 + ["---:"] * (len(samples) + 1),
        ),
        "",
        f"Accuracy (mean over the seeds) of every (window, samples seen) prediction made in each {bin_s:.1f} s bin "
        "of time before contact, with the predictions it counts:",
        "",
        *_table(
            rows,
            ["study", "frame", "source", *(f"{b:.1f} to {b + bin_s:.1f} s" for b in lowers)],
            ["---"] * 3 + ["---:"] * len(lowers),
        ),
        "",
        f"![early recognition against time before contact]({figure.relative_to(out)})",
        "",
    ]


def perception_line(sources: Iterable[str]) -> str:
    """Which depth detector each depth run key of ``sources`` used, e.g. ``model (depth runs) and thesis
    (depth-thesis runs)``; ``none`` without depth runs."""
    parts = [f"{DEPTH_MODES[s]} ({s} runs)" for s in sources if s in DEPTH_MODES]
    return " and ".join(parts) or "none"


def _image_bags(experiment: Experiment) -> list[str]:
    """The report's line on the bags that hold camera images (none: no line)."""
    imaged = [stage for stage in experiment.plan.graphs if stage.image_trials and experiment.bag(stage.name).is_dir()]
    if not imaged:
        return []
    where = ", ".join(f"`bags/{stage.name}`" for stage in imaged)
    return [
        "",
        f"{where} also hold{'s' if len(imaged) == 1 else ''} every observer's colour and depth images of the first "
        f"{imaged[0].image_trials} trials (`/af/observer_<k>/color/image_raw`, `depth/image_raw`): open the bag in "
        "Foxglove with `docs/foxglove-layout.json` to see the scene, the detections and the frames.",
    ]


def write_report(experiment: Experiment, runs: list[dict[str, Any]], minutes: float) -> dict[str, Any]:
    """Write ``results.json``, ``report.md``, ``report.html`` and the figures from ``runs`` (the model stages'
    evaluations, :func:`collect_runs`) and the test bags; returns the results. ``minutes``: the wall time of the
    stages, over every invocation that ran them."""
    from af_experiment.figures import plot_trajectories
    from af_predictor.plots import plot_results

    out, profile = experiment.out, experiment.profile
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    perception, deviations, sections = {}, {}, []
    for study in profile.studies:
        lines = [f"## {study.name}: figures and data", ""]
        for run in runs:
            if (run["study"], run["setting"]) == (study.study, study.setting):
                run["figure"] = f"figures/{study.name}-{run['source']}-{run['frame']}.png"
                plot_results(run, out / run["figure"])
                lines += _figure_lines(run)
        bags = _test_bags(experiment, study)
        if not all((bag / "metadata.yaml").is_file() for bag in bags):
            sections += lines
            continue
        study_bags = StudyBags.load(bags)
        depth_sources = [source for source in experiment.sources if window_source(source) == "depth"]
        for source in depth_sources:
            mode_bags, key = _test_bags(experiment, study, source), perception_key(study.name, source)
            if not all((bag / "metadata.yaml").is_file() for bag in mode_bags):
                continue
            loaded = study_bags if mode_bags == bags else StudyBags.load(mode_bags)
            table = perception_table(loaded, study)
            table.write(out / "perception" / key)
            perception[key] = table.to_dict()
            deviations[key] = window_deviations(loaded.windows, loaded.events)
            mode, sensor = perception_of(source, profile.sensor)
            lines += [
                f"### Depth-perception error, {mode} detector, {sensor} sensor ({source} runs; test trials, every "
                "observer; like thesis tables 1-6)",
                "",
                "Mean ± std of the 3D distance between the depth detector's estimate and the simulator's position, "
                "over the samples the detector saw, and in brackets the fraction it did not see (the thesis "
                f"replaced those by a 5 m placeholder). CSV: `perception/{key}/perception_errors.csv`.",
                "",
                table.markdown().replace("### ", "#### "),
            ]
        if depth_sources:
            frames = camera_frames(
                study_bags, study, list(profile.observers), profile.hand_model, figures / f"{study.name}-frames.png"
            )
            if frames is not None:
                lines += ["### One camera frame per viewpoint (like thesis figure 25)", ""]
                lines += [f"![camera frames]({frames.relative_to(out)})", ""]
        trajectories = plot_trajectories(study_bags.trials(), figures / f"{study.name}-trajectories.png")
        lines += ["### Sample trajectories (like thesis figures 9-10)", ""]
        lines += [f"![trajectories]({trajectories.relative_to(out)})", ""]
        first = study == profile.studies[0]  # the plain names; a second study's carry its name
        lines += sequence_lines(study_bags, out, "sequences" if first else f"sequences_{study.name}")
        sections += lines
    results = {
        "profile": profile.name,
        "viewpoints_deg": list(topics.REPORT_AXIS_DEG),
        "minutes": round(minutes, 2),
        "settings": json.loads((out / "profile.json").read_text()),
        "runs": runs,
        "perception_error_cm": perception,
    }
    write_atomic(out / "results.json", json.dumps(results, indent=1, allow_nan=False) + "\n")
    short = []
    for run in runs:
        name = f"{run['study']}-{run['setting']}"
        key = perception_key(name, run["source"])
        found = shortfalls(run, perception.get(key), deviations.get(key))
        if found:
            short += [f"- {run['frame'].upper()}, {run['source']} data, {name}:"]
            short += [f"    - {line}" for line in found]  # four spaces: a nested list in Markdown
    if not short:
        short = [
            "Every AF cell reaches its target over all test trials (0.98 with simulator data, 0.95 with depth data)."
        ]
    seeds = ", ".join(map(str, profile.seeds))
    epochs = profile.epochs or "the thesis's"
    text = [
        f"# AF mirror experiment: profile {profile.name}",
        "",
        f"{profile.summary}. Through the live graph (sim in lockstep, a camera, a depth detector and a simulator "
        f"detector per observer, transformer, recorder; {profile.sensor} depth sensor, depth detectors: "
        f"{perception_line(experiment.sources)}); trained on the actor's view (0 deg) of the training "
        f"trials, tested on other trials from observers {list(profile.observers)}; seeds {seeds}, {epochs} epochs; "
        f"gripper model fit {'on' if profile.hand_model else 'off'}; {minutes:.1f} minutes of graph runs and training.",
        "",
        effect_targets_line(runs),
        "",
        "## Headline: action accuracy over all test trials and over the windows made",
        "",
        HEADLINE_NOTE,
        "",
        *headline_table(runs),
        "",
        *perception_modes_lines(runs, out),
        "## Frame kinds side by side (accuracy over all test trials)",
        "",
        "The AF and EF of the thesis beside the baselines trained on the same windows (docs/predictor.md): "
        "`ef-rot` (EF, training windows turned about z), `hand-af` (AF axes, origin at the hand at the vicinity "
        "entry), `pca` (x along the window's principal horizontal direction), `view-adaptive` (a subnetwork "
        "turns and shifts the EF window before the MLP).",
        "",
        *frames_table(runs),
        "",
        *rmse_epochs_lines(runs, out),
        *calibration_lines(runs, out),
        *early_lines(runs, out),
        "## Against the thesis",
        "",
        *thesis_table(runs),
        "",
        "## Where an AF viewpoint falls short of its target, and why",
        "",
        *short,
        "",
        "Figures: accuracy, angle RMSE and effect RMSE over the viewpoint difference, a line per action with its "
        "band of ± one standard deviation over the seeds (clipped to what the metric can take: accuracy 0-1, "
        "errors from 0). Each is also in `figures/` as PNG (300 dpi), SVG and PDF.",
        "",
        *sections,
        "## Files",
        "",
        "`results.json` (every number above), `eval/<run>/results.{json,csv,png}`, `models/*.afm`, `bags/` "
        "(rosbag2 + mcap: world states, detections, windows, trial events), `logs/` (each graph's launcher log, "
        "node logs and parameter files), `perception/`, `figures/` (every figure as PNG, SVG and PDF). `af report DIR` "
        "rebuilds this report from `results.json` and the bags.",
        *_image_bags(experiment),
        "",
    ]
    write_atomic(out / "report.md", "\n".join(text))
    write_atomic(out / "report.html", html_page(f"AF mirror experiment: {profile.name}", "\n".join(text), out))
    return results


def rebuild_report(experiment: Experiment, results: dict[str, Any]) -> dict[str, Any]:
    """``af report``: the report of ``experiment`` again from its ``results`` (the contents of its
    ``results.json``: nothing is trained or evaluated again) and its bags."""
    return write_report(experiment, results["runs"], results["minutes"])


_IMAGE = re.compile(r'(<img\b[^>]*?\bsrc=")([^"]+)(")')


def embed_images(html: str, base: Path) -> str:
    """``html`` with every ``<img src>`` that names a file under ``base`` replaced by a data URI of it (its SVG
    sibling when there is one: vector, and smaller than a 300 dpi PNG), so that the page is one file."""

    def inline(match: re.Match) -> str:
        path = base / match.group(2)
        if match.group(2).startswith("data:") or not path.is_file():
            return match.group(0)
        svg = path.with_suffix(".svg")
        chosen, kind = (svg, "image/svg+xml") if svg.is_file() else (path, mimetypes.guess_type(path.name)[0])
        data = base64.b64encode(chosen.read_bytes()).decode("ascii")
        return f"{match.group(1)}data:{kind};base64,{data}{match.group(3)}"

    return _IMAGE.sub(inline, html)


def html_page(title: str, text: str, base: Path) -> str:
    """The Markdown ``text`` as one self-contained HTML page: its images (relative to ``base``) embedded."""
    import markdown

    body = markdown.markdown(text, extensions=["tables"])
    return HTML.format(title=title, body=embed_images(body, base))


HTML = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: system-ui, sans-serif; max-width: 75em; margin: 2em auto; padding: 0 1em; line-height: 1.4; }}
table {{ border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }}
th, td {{ border: 1px solid #ccc; padding: 0.2em 0.5em; }}
th {{ background: #f0f0f0; }}
img {{ max-width: 100%; }}
code {{ background: #f4f4f4; padding: 0 0.2em; }}
</style></head>
<body>
{body}
</body></html>
"""
