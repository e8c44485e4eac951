"""Run one simulated trial without ROS and print its outcome.

Examples::

    af trial --action push --object vertical_cylinder --angle -90 --json
    af trial --action bring_left --object sphere --study multi --setting variable --seed 7

Angles follow af_sim's convention: the direction from the object to the approach point P1, measured from the
robot's left (+y) towards +x; -90 puts P1 between robot and object. Positions are world metres (x forward
from the robot, y to its left, z up). Without --angle or --position the trial draws them from --seed.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from af_core.cli import UsageError

HELP = "run one simulated trial (no ROS) and print its outcome"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from af_sim import actions, trial, world

    parser.add_argument("--action", required=True, help=f"one of {', '.join(actions.ACTIONS)}")
    parser.add_argument("--object", required=True, dest="object_type", help=f"one of {', '.join(world.OBJECT_TYPES)}")
    parser.add_argument("--angle", type=float, help="action angle, degrees (default: drawn from --seed)")
    parser.add_argument("--study", default="single", help="single or multi (default single)")
    parser.add_argument("--setting", help=f"one of {', '.join(trial.SETTINGS)} (default: the study's for the action)")
    parser.add_argument("--position", help="object centre X,Y[,Z], metres (default: from the setting)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the drawn angle and position (default 0)")
    parser.add_argument("--json", action="store_true", help="print the whole trial as one JSON object")


def _position(text: str | None) -> list[float] | None:
    if text is None:
        return None
    try:
        return [float(part) for part in text.split(",")]
    except ValueError:
        raise UsageError(f"bad --position {text!r}: expected X,Y or X,Y,Z in metres, e.g. 0.47,0.0") from None


def run(args: argparse.Namespace) -> int:
    from af_sim.trial import TrialInputError, TrialRunner, make_trial_spec

    try:
        spec = make_trial_spec(
            args.action,
            args.object_type,
            study=args.study,
            setting=args.setting,
            angle_deg=args.angle,
            position=_position(args.position),
            seed=args.seed,
        )
    except TrialInputError as error:
        raise UsageError(str(error)) from None
    with TrialRunner() as runner:
        result = runner.run(spec)
    if args.json:
        print(json.dumps(result.to_json()))
        return 0
    effect_cm = np.round(result.effect * 100, 1).tolist()
    print(f"{spec.study} study, {spec.setting} setting: {spec.action} {spec.object_type} at {spec.angle_deg:.1f} deg")
    print(f"  object start {np.round(result.object_initial, 3).tolist()} m, effect {effect_cm} cm")
    print(f"  tilt {result.object_tilt_deg:.1f} deg, grasped {result.grasped}, {len(result.stamps)} samples")
    if result.goal is not None:
        print(f"  distance to goal {np.linalg.norm(result.object_final - result.goal) * 100:.1f} cm")
    return 0
