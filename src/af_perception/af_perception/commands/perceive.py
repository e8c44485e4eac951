"""Run one trial with af_sim's trial runner and perceive it from the chosen viewpoints; prints JSON.

Prints the trial JSON (af_sim's TrialResult.to_json) with a "viewpoints" block added: per viewpoint the
perceived hand and object positions per sample (null when not visible), the simulator's positions in the same
observer frame, visibility flags and blob pixel counts. ACTION, OBJECT and the trial options are those of
'af trial'.

Examples:
  af perceive push sphere --viewpoints 0,90,180 --source depth
  af perceive bring_left vertical_cylinder --viewpoints all --source sim --seed 3
"""

from __future__ import annotations

import argparse
import json

from af_core.arguments import int_in, viewpoints
from af_sim.commands.trial import add_trial_arguments, make_spec

HELP = "run a trial and perceive it from observer cameras (depth) or ground truth (sim); prints JSON"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_trial_arguments(parser, "multi")
    parser.add_argument("--viewpoints", type=viewpoints, default="all", help="'all' (default) or degrees like 0,30,-90")
    parser.add_argument(
        "--source", default="depth", choices=("depth", "sim"), help="depth cameras (default) or simulator truth"
    )
    parser.add_argument(
        "--downsample", type=int_in(1, 32), default=None, help="Kinect image down-sampling factor, 1..32 (default 4)"
    )
    add_perception_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print JSON (the only output format; kept for scripts)")


def add_perception_arguments(parser: argparse.ArgumentParser) -> None:
    """``--perception`` and ``--sensor``, shared by the commands that perceive rendered frames."""
    parser.add_argument(
        "--perception",
        default="model",
        choices=("thesis", "model"),
        help="depth detector: model (shape fits, hand model; default) or thesis (closest points)",
    )
    parser.add_argument(
        "--sensor",
        default="kinect",
        choices=("kinect", "ideal"),
        help="depth sensor: kinect (noise, holes; default) or ideal (exact rendered depth)",
    )


def perceive_json(
    trial_json: dict,
    result,
    viewpoints,
    source: str,
    downsample: int | None,
    perception: str = "model",
    sensor: str = "kinect",
) -> dict:
    """``trial_json`` plus a ``viewpoints`` block: the function ``af trial --viewpoints/--source`` can call."""
    from af_perception import camera
    from af_perception.pipeline import perceive_trial
    from af_perception.scene import SimScene

    with SimScene(result.spec.study, result.spec.setting) as scene:
        views = perceive_trial(scene, result, viewpoints, source, downsample or camera.DEFAULT_DOWNSAMPLE,
                               perception=perception, sensor=sensor)  # fmt: skip
    blocks = {str(vp): view.to_json() for vp, view in views.items()}
    return {**trial_json, "perception": perception, "sensor": sensor, "viewpoints": blocks}


def run(args: argparse.Namespace) -> int:
    from af_sim.trial import TrialRunner

    spec = make_spec(args)
    with TrialRunner() as runner:
        result = runner.run(spec)
    views = perceive_json(result.to_json(), result, args.viewpoints, args.source, args.downsample, args.perception,
                          args.sensor)  # fmt: skip
    print(json.dumps(views))
    return 0
