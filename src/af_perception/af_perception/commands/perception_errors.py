"""Depth-perception error tables (thesis tables 1-6): run trials of every action and object of the multi-object
fixed setting, perceive them from the twelve viewpoints and write mean ± std of the 3D error (cm) per viewpoint
and action, for the gripper and the object, with the fraction of unseen samples, as Markdown and CSV."""

from __future__ import annotations

from pathlib import Path

from tqdm import tqdm

from af_core.cli import UsageError
from af_core.topics import parse_viewpoints

HELP = "write depth-perception error tables (Markdown and CSV) over N trials per action and object"


def add_arguments(parser) -> None:
    parser.add_argument("--trials", type=int, default=3, help="trials per action and object (default 3)")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--objects", default="sphere,vertical_cylinder,horizontal_cylinder")
    parser.add_argument("--actions", default="push,bring_to_mouth,move_away,bring_left,bring_right")
    parser.add_argument("--viewpoints", default="all", help="'all' or degrees like 0,30,-90")
    parser.add_argument("--downsample", type=int, default=None, help="Kinect image down-sampling factor")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first trial (then +1 per trial)")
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


def run(args) -> int:
    from af_perception import camera
    from af_perception.errors import ErrorTable
    from af_perception.pipeline import perceive_trial
    from af_perception.scene import SimScene
    from af_sim.trial import TrialInputError, TrialRunner, make_trial_spec

    if args.trials < 1:
        raise UsageError(f"--trials must be >= 1, got {args.trials}")
    try:
        viewpoints = parse_viewpoints(args.viewpoints)
        downsample = args.downsample or camera.DEFAULT_DOWNSAMPLE
        camera.kinect(downsample)
        specs = [
            make_trial_spec(action, obj, study="multi", setting="fixed", seed=args.seed + k)
            for obj in args.objects.split(",")
            for action in args.actions.split(",")
            for k in range(args.trials)
        ]
    except (TrialInputError, ValueError) as error:
        raise UsageError(str(error)) from None
    table = ErrorTable()
    with TrialRunner() as runner, SimScene("multi") as scene:
        for spec in tqdm(specs, desc="trials", unit="trial"):
            result = runner.run(spec)
            views = perceive_trial(scene, result, viewpoints, "depth", downsample, perception=args.perception,
                                   sensor=args.sensor)  # fmt: skip
            table.add(spec.object_type, spec.action, views)
    caption = f"Perception `{args.perception}`, sensor `{args.sensor}`, {args.trials} trial(s) per action and object."
    for path in table.write(args.out, caption):
        print(path)
    return 0
