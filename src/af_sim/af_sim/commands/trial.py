"""Run one simulated trial without ROS and print its outcome.

Angles follow af_sim's convention: the direction from the object to the approach point P1, measured from the
robot's left (+y) towards +x; -90 puts P1 between robot and object. Positions are world metres (x forward
from the robot, y to its left, z up). Without --angle or --position the trial draws them from --seed.

Examples:
  af trial push vertical_cylinder --angle -90 --json
  af trial bring_left sphere --study multi --setting variable --seed 7
"""

from __future__ import annotations

import argparse
import json
import math

from af_core.arguments import finite_float, int_in
from af_core.cli import UsageError
from af_core.study import ACTIONS, OBJECT_TYPES, SETTINGS, STUDIES

HELP = "run one simulated trial (no ROS) and print its outcome"


def add_trial_arguments(parser: argparse.ArgumentParser, default_study: str) -> None:
    """ACTION OBJECT and the options that choose a trial's inputs: shared by ``af trial`` and ``af perceive``."""
    action = parser.add_argument("action", metavar="ACTION", help=f"action: {', '.join(ACTIONS)}")
    action.completer = lambda **_: ACTIONS  # argcomplete: offered on TAB (not choices: the study decides)
    obj = parser.add_argument("object_type", metavar="OBJECT", help=f"object: {', '.join(OBJECT_TYPES)}")
    obj.completer = lambda **_: OBJECT_TYPES
    parser.add_argument(
        "--study", choices=STUDIES, default=default_study, help=f"single or multi (default {default_study})"
    )
    parser.add_argument("--setting", choices=SETTINGS, help="fixed or variable (default: the study's for the action)")
    parser.add_argument("--angle", type=finite_float, help="action angle, degrees (default: drawn from --seed)")
    parser.add_argument("--seed", type=int_in(0), default=0, help="seed of the drawn inputs (default 0)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_trial_arguments(parser, "single")
    parser.add_argument("--position", help="object centre X,Y[,Z], metres (default: from the setting)")
    parser.add_argument("--json", action="store_true", help="print the whole trial as one JSON object")


def _position(text: str | None) -> list[float] | None:
    if text is None:
        return None
    try:
        values = [float(part) for part in text.split(",")]
    except ValueError:
        values = []
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise UsageError(f"bad --position {text!r}: expected X,Y or X,Y,Z in metres, e.g. 0.47,0.0")
    return values


def make_spec(args: argparse.Namespace, position: list[float] | None = None):
    """The trial spec the ACTION OBJECT arguments and options name; UsageError naming a bad one."""
    from af_sim.trial import TrialInputError, make_trial_spec

    try:
        return make_trial_spec(
            args.action,
            args.object_type,
            study=args.study,
            setting=args.setting,
            angle_deg=args.angle,
            position=position,
            seed=args.seed,
        )
    except TrialInputError as error:
        raise UsageError(str(error)) from None


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from af_sim.trial import TrialRunner

    spec = make_spec(args, _position(args.position))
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
