"""Run one trial with af_sim's trial runner and perceive it from the chosen viewpoints.

Prints the trial JSON (``af_sim``'s ``TrialResult.to_json``) with a ``viewpoints`` block added: per viewpoint
the perceived hand and object positions per sample (null when not visible), the simulator's positions in the
same observer frame, visibility flags and blob pixel counts.
"""

from __future__ import annotations

import json

from af_core.cli import UsageError
from af_core.topics import parse_viewpoints

HELP = "run a trial and perceive it from observer cameras (depth) or ground truth (sim); prints JSON"


def add_arguments(parser) -> None:
    parser.add_argument("action", help="action name, e.g. push, bring_left")
    parser.add_argument("object", help="vertical_cylinder, sphere or horizontal_cylinder")
    parser.add_argument("--study", default="multi", help="single or multi (default multi)")
    parser.add_argument("--setting", default=None, help="fixed or variable (default: the study's)")
    parser.add_argument("--angle", type=float, default=None, help="action angle, degrees (default: drawn)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the drawn inputs")
    parser.add_argument("--viewpoints", default="all", help="'all' or degrees like 0,30,-90")
    parser.add_argument("--source", default="depth", choices=("depth", "sim"))
    parser.add_argument("--downsample", type=int, default=None, help="Kinect image down-sampling factor")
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
    parser.add_argument("--json", action="store_true", help="print JSON (the only output format)")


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


def run(args) -> int:
    from af_sim.trial import TrialInputError, TrialRunner, make_trial_spec

    try:
        viewpoints = parse_viewpoints(args.viewpoints)
        spec = make_trial_spec(args.action, args.object, study=args.study, setting=args.setting,
                               angle_deg=args.angle, seed=args.seed)  # fmt: skip
        if args.downsample is not None and not 1 <= args.downsample <= 32:
            raise ValueError(f"--downsample must be in 1..32, got {args.downsample}")
    except (TrialInputError, ValueError) as error:
        raise UsageError(str(error)) from None
    with TrialRunner() as runner:
        result = runner.run(spec)
    views = perceive_json(result.to_json(), result, viewpoints, args.source, args.downsample, args.perception,
                          args.sensor)  # fmt: skip
    print(json.dumps(views))
    return 0
