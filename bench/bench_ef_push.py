"""EF push: what the egocentric network sees of push beside the other actions, from every viewpoint.

Thesis figure 19 finds the EF's push accuracy "conspicuously high" from every viewpoint; this prints, for an
``af experiment`` directory (its test bags and its EF model of the simulator source), the figures behind the
EF push curve (docs/experiment.md, "EF push"):

1. the push trajectory as planned (no physics): the via-point heights above the table, the circle's radius, and
   the gripper's speed at each via-point knot (whether the hand stops at P1);
2. per action, the actor-view (0 deg) test windows: mean height of the window above the object centre, mean step
   between samples, horizontal heading of the window's net motion (EF, degrees from x), its length;
3. per viewpoint, the EF model's push accuracy, what it takes push for (counts of its predicted actions over
   seeds and windows), and which action's actor-view training window lies nearest each push window (the
   network's scaled inputs, Euclidean): what the rotation of the egocentric view makes push look like.

With ``--simulate N`` it also runs N training and ``--test-trials`` test trials per action and object of the
multi-object fixed setting without ROS (simulator-provided windows from every observer), once with push as
planned and once with push along one clamped spline through its four via-points (the thesis's wording, chapter
IV), trains an EF ensemble on the actor's view of each and prints EF push accuracy per viewpoint for both.

Example: .venv/bin/python bench/bench_ef_push.py --dir out/quick --simulate 8
"""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter
from pathlib import Path

import numpy as np

STUDY = "multi-fixed"


def planned_push() -> list[str]:
    """Lines on the commanded push trajectory of the multi-object fixed setting (object at its fixed place)."""
    from af_sim import actions, robot, trial, world

    lines = []
    spec = trial.make_trial_spec("push", "vertical_cylinder", study="multi", setting="fixed", seed=0)
    with world.World(robot.START_JOINTS) as built:
        built.reset("vertical_cylinder", "multi", spec.object_position)
        plan = actions.plan_action(built, "push", "vertical_cylinder", -90.0, spec.object_position)
        path = []
        for q in plan.joint_samples:
            built.set_joints(dict(zip(actions.IK_JOINTS, q, strict=True)))
            path.append(built.link_pose(actions.TOOL_LINK)[0])
    path = np.array(path)
    heights = (plan.via_points[1:, 2] - world.TABLE_TOP_Z) * 100
    radius = np.linalg.norm(plan.via_points[1, :2] - plan.via_points[2, :2]) * 100
    lines.append(f"push at -90 deg: P1, P2, P3 at {', '.join(f'{h:.1f}' for h in heights)} cm above the table; "
                 f"P1 {radius:.1f} cm from the object centre; spline knots {actions.ACTIONS['push'].knots}, "
                 f"split at P{actions.ACTIONS['push'].stop} (zero velocity there)")  # fmt: skip
    speed = np.linalg.norm(np.gradient(path, axis=0), axis=1) * 100  # cm per sample
    knots = actions.ACTIONS["push"].knots
    lines.append("gripper speed at the knots P0..P3 (cm per sample): " + ", ".join(f"{speed[k]:.2f}" for k in knots))
    lines.append("gripper speed per sample (cm): " + " ".join(f"{s:.1f}" for s in speed))
    return lines


def one_spline_plan(plan, action: str, world):
    """``plan`` with push and poke along one clamped spline through all four via-points (no stop at P1)."""
    from dataclasses import replace

    from scipy.interpolate import CubicSpline

    from af_sim import actions

    if action not in ("push", "poke"):
        return plan
    q = np.stack([solution.joints for solution in plan.ik])
    knots = np.array(actions.ACTIONS[action].knots, dtype=float)
    samples = CubicSpline(knots, q, bc_type="clamped")(np.arange(actions.SAMPLE_INTERVALS + 1, dtype=float))
    lower = np.array([world.joint_limits[n][0] for n in actions.IK_JOINTS])
    upper = np.array([world.joint_limits[n][1] for n in actions.IK_JOINTS])
    return replace(plan, joint_samples=np.clip(samples, lower, upper))


def simulated_trials(per_combination: int, first_seed: int, one_spline: bool, only: str | None = None) -> list[dict]:
    """``af trial --json`` objects of ``per_combination`` trials per action and object (multi fixed; seeds from
    ``first_seed``), push planned as now or along one spline; ``only``: that action alone."""
    from af_sim import actions, trial

    planned = actions.plan_action
    if one_spline:
        actions.plan_action = lambda world, action, *rest: one_spline_plan(planned(world, action, *rest), action, world)
    try:
        trials = []
        with trial.TrialRunner() as runner:
            for action in trial.STUDY_ACTIONS["multi"] if only is None else (only,):
                for obj in trial.STUDY_OBJECTS["multi"]:
                    for seed in range(first_seed, first_seed + per_combination):
                        spec = trial.make_trial_spec(action, obj, study="multi", setting="fixed", seed=seed)
                        trials.append(runner.run(spec).to_json())
    finally:
        actions.plan_action = planned
    return trials


def ef_push_accuracy(train: list[dict], test: list[dict], epochs: int, seeds: tuple[int, ...]) -> dict[int, float]:
    """EF push accuracy per viewpoint (mean over seeds and test windows) of an EF ensemble trained on the
    actor's view of ``train`` and tested on ``test`` (simulator-provided windows)."""
    from af_predictor.dataset import build_dataset
    from af_predictor.layout import study_layout
    from af_predictor.modelfile import PredictorModel
    from af_predictor.predict import member_outputs
    from af_predictor.sources import records_from_trial
    from af_predictor.train import TrainConfig, train_ensemble

    def dataset(trials: list[dict], split: str, offset: int):
        records = [r for i, t in enumerate(trials) for r in records_from_trial(t, offset + i, "ef")[0]]
        return build_dataset(records, study_layout("multi"), "ef", "sim", 0, split)

    fit, held = dataset(train, "train", 1).training(), dataset(test, "test", 1 + len(train))
    trained = train_ensemble(fit.X, fit.Y, TrainConfig(epochs=epochs, seeds=seeds))
    model = PredictorModel.from_training(trained, fit.layout, "ef", "sim", fit.sha256(), len(fit), "fixed")
    layout = model.layout
    predicted = np.argmax(member_outputs(model, held.X)[..., layout.action], axis=-1)
    truth = np.argmax(held.Y[:, layout.action], axis=-1)
    push = held.action == "push"
    return {
        int(v): float((predicted == truth)[:, push & (held.viewpoint_deg == v)].mean())
        for v in sorted(set(held.viewpoint_deg.tolist()), key=lambda v: (abs(v), v))
    }


def window_features(hand: np.ndarray) -> tuple[float, float, float, float]:
    """Mean height (cm), mean step (cm), heading of the net horizontal motion (deg from x) and its length (cm) of
    window ``hand`` (W, 3) in its frame (origin at the object)."""
    net = hand[-1] - hand[0]
    steps = np.linalg.norm(np.diff(hand, axis=0), axis=1)
    return (
        100 * hand[:, 2].mean(),
        100 * steps.mean(),
        math.degrees(math.atan2(net[1], net[0])),
        100 * np.linalg.norm(net[:2]),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    parser.add_argument("--dir", type=Path, help="af experiment directory (e.g. out/quick) to measure")
    parser.add_argument("--simulate", type=int, default=0, metavar="N", help="training trials per action and object")
    parser.add_argument("--test-trials", type=int, default=3, help="test trials per action and object (default 3)")
    parser.add_argument("--epochs", type=int, default=1000, help="EF training epochs with --simulate (default 1000)")
    parser.add_argument("--json", action="store_true", help="end with one JSON object of the figures")
    args = parser.parse_args()
    if args.simulate:
        simulated(args)
    if args.dir is None:
        return
    results = json.loads((args.dir / "results.json").read_text())
    run = next(r for r in results["runs"] if (r["frame"], r["source"]) == ("ef", "sim"))
    bags = [args.dir / b for b in run["test_bags"]]

    from af_predictor.dataset import build_dataset
    from af_predictor.modelfile import load_model
    from af_predictor.predict import member_outputs
    from af_predictor.sources import records_from_bags

    for line in planned_push():
        print(line)
    model = load_model(args.dir / run["model"])
    found = records_from_bags(bags, "ef", "sim", "simulator")
    data = build_dataset(found.records, model.layout, "ef", "sim", 0, "test", found.trials, found.observers)
    layout, actions_ = model.layout, list(model.layout.actions)
    hands = {(r.trial_id, r.viewpoint_deg): r.hand for r in found.records}
    print("\nactor-view (0 deg) test windows, mean over trials: height above the object centre, step, heading, length")
    actor = data.viewpoint_deg == 0
    features = {}
    for action in actions_:
        rows = [window_features(hands[(t, 0)]) for t in data.trial_id[actor & (data.action == action)]]
        features[action] = np.mean(rows, axis=0).round(2).tolist()
        h, step, heading, length = features[action]
        print(f"  {action:15s} height {h:6.2f} cm  step {step:5.2f} cm  heading {heading:7.1f} deg  "
              f"length {length:5.2f} cm")  # fmt: skip
    outputs = member_outputs(model, data.X)  # (S, N, out)
    predicted = np.argmax(outputs[..., layout.action], axis=-1)
    scaled = model.x_scaler.transform(data.X)
    trained = records_from_bags([args.dir / b for b in run["train_bags"]], "ef", "sim", "simulator")
    fit = build_dataset(trained.records, model.layout, "ef", "sim", 0, "train", trained.trials, trained.observers)
    fit = fit.training()
    reference, reference_action = model.x_scaler.transform(fit.X), fit.action
    print("\nEF push per viewpoint: accuracy (mean over seeds), what it is taken for, the nearest actor-view window")
    per_view = {}
    for viewpoint in sorted(set(data.viewpoint_deg.tolist()), key=lambda v: (abs(v), v)):
        mask = (data.viewpoint_deg == viewpoint) & (data.action == "push")
        if not mask.any():
            continue
        taken = Counter(actions_[i] for i in predicted[:, mask].ravel())
        accuracy = taken["push"] / predicted[:, mask].size
        nearest = Counter()
        for row in scaled[mask]:
            nearest[str(reference_action[np.argmin(np.linalg.norm(reference - row, axis=1))])] += 1
        per_view[viewpoint] = {"accuracy": round(accuracy, 3), "taken_for": dict(taken), "nearest": dict(nearest)}
        print(f"  {viewpoint:5d} deg: accuracy {accuracy:4.2f}  taken for {dict(taken.most_common())}  "
              f"nearest {dict(nearest.most_common())}")  # fmt: skip
    if args.json:
        print(json.dumps({"actor_window_features": features, "push_per_viewpoint": per_view}))


def simulated(args: argparse.Namespace) -> None:
    """The ``--simulate`` comparison: EF push accuracy per viewpoint with push as planned and along one spline."""
    import time

    started = time.monotonic()
    train = simulated_trials(args.simulate, 0, False)
    test = simulated_trials(args.test_trials, 1000, False)
    others_train = [t for t in train if t["action"] != "push"]
    others_test = [t for t in test if t["action"] != "push"]
    spline_train = others_train + simulated_trials(args.simulate, 0, True, "push")
    spline_test = others_test + simulated_trials(args.test_trials, 1000, True, "push")
    print(f"simulated {len(train) + len(test)} trials (+ the push ones again) in {time.monotonic() - started:.0f} s")
    seeds = (7, 13, 26)
    for name, (fit, held) in {"as planned": (train, test), "one spline": (spline_train, spline_test)}.items():
        accuracy = ef_push_accuracy(fit, held, args.epochs, seeds)
        effects = [100 * np.linalg.norm(np.subtract(t["object_final"], t["object_initial"])) for t in held
                   if t["action"] == "push"]  # fmt: skip
        print(f"EF push accuracy, push {name} (test push effects {np.min(effects):.1f}-{np.max(effects):.1f} cm): "
              + "  ".join(f"{v}: {a:.2f}" for v, a in accuracy.items()))  # fmt: skip


if __name__ == "__main__":
    main()
