"""Depth-perception error tables (thesis tables 1-6) of the multi-object fixed setting.

Runs --trials trials of every action and object, perceives them from the viewpoints and writes mean and std
of the 3D error (cm) per viewpoint and action, for the gripper and the object, with the fraction of unseen
samples, as Markdown and CSV files into --out.

Examples:
  af perception-errors --trials 3 --out out/perception_errors
  af perception-errors --trials 1 --objects sphere --actions push,move_away --viewpoints 0,180 --out /tmp/pe
"""

from __future__ import annotations

import argparse

from af_core.arguments import int_in, name_list, output_dir, viewpoints
from af_core.cli import UsageError
from af_core.study import STUDY_ACTIONS, STUDY_OBJECTS
from af_perception.commands.perceive import add_perception_arguments

HELP = "write depth-perception error tables (Markdown and CSV) over N trials per action and object"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--trials", type=int_in(1), default=3, help="trials per action and object (default 3)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory (created if needed)")
    parser.add_argument(
        "--objects",
        type=name_list,
        default=STUDY_OBJECTS["multi"],
        help=f"comma-separated objects (default {','.join(STUDY_OBJECTS['multi'])})",
    )
    parser.add_argument(
        "--actions",
        type=name_list,
        default=STUDY_ACTIONS["multi"],
        help=f"comma-separated actions (default {','.join(STUDY_ACTIONS['multi'])})",
    )
    parser.add_argument("--viewpoints", type=viewpoints, default="all", help="'all' (default) or degrees like 0,30,-90")
    parser.add_argument(
        "--downsample", type=int_in(1, 32), default=None, help="Kinect image down-sampling factor, 1..32 (default 4)"
    )
    parser.add_argument(
        "--seed", type=int_in(0), default=0, help="seed of the first trial, then +1 per trial (default 0)"
    )
    add_perception_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from af_perception import camera
    from af_perception.errors import ErrorTable
    from af_perception.pipeline import perceive_trial
    from af_perception.scene import SimScene
    from af_sim.trial import TrialInputError, TrialRunner, make_trial_spec

    try:
        downsample = args.downsample or camera.DEFAULT_DOWNSAMPLE
        camera.kinect(downsample)
        specs = [
            make_trial_spec(action, obj, study="multi", setting="fixed", seed=args.seed + k)
            for obj in args.objects
            for action in args.actions
            for k in range(args.trials)
        ]
    except (TrialInputError, ValueError) as error:
        raise UsageError(str(error)) from None
    out = output_dir(args.out, "--out")
    table = ErrorTable()
    with TrialRunner() as runner, SimScene("multi") as scene:
        for spec in tqdm(specs, desc="trials", unit="trial"):
            result = runner.run(spec)
            views = perceive_trial(scene, result, args.viewpoints, "depth", downsample, perception=args.perception,
                                   sensor=args.sensor)  # fmt: skip
            table.add(spec.object_type, spec.action, views)
    caption = f"Perception `{args.perception}`, sensor `{args.sensor}`, {args.trials} trial(s) per action and object."
    for path in table.write(out, caption):
        print(path)
    return 0
