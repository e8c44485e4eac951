"""Benchmark: render + detect all twelve observer views of five ticks of a trial, against the bare pybullet render.

Prints milliseconds per view for both and their ratio (target: render+detect at most 1.3x the bare render at the
default resolution), the same ratio without the gripper model fit (colour blobs only), and the object and hand
errors per down-sampling factor (the error-versus-cost table of docs/perception.md). No ROS involved.
Last, at the default resolution, the detection alone per view for each perception mode on the same Kinect-profile
frames (the thesis mode's graphs of ``af experiment --perception both`` detect with the cheaper one).

    .venv/bin/python bench/bench_perception.py [--repeats 3] [--downsample 1,2,4,8]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from af_core.topics import VIEWPOINTS_DEG
from af_perception import camera as camera_model
from af_perception.detector import detect
from af_perception.names import PERCEPTIONS
from af_perception.observer_detector import ObserverDetector, hand_target
from af_perception.render import Renderer
from af_perception.scene import SimScene
from af_perception.sensor import measure, sensor_rng
from af_sim.trial import TrialRunner, make_trial_spec


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--downsample", default="1,2,4,8")
    args = parser.parse_args()
    with TrialRunner() as runner:
        result = runner.run(make_trial_spec("bring_left", "sphere", study="multi", setting="fixed", seed=1))
    ticks = (4, 6, 8, 12, 16)  # approach, grasp and carry: the hand near the object, both in most views
    with SimScene() as scene:
        targets = {
            model: ObserverDetector("multi", hand=hand_target(model=model)).targets("sphere") for model in (True, False)
        }
        print(f"12 views x {len(ticks)} ticks, {args.repeats} repeats; ms per view (median over repeats)")
        print("| downsample | image | bare render ms | render+detect ms | ratio | ratio without gripper model | "
              "object error cm (mean, max) | hand error cm (mean, max; visible) |")  # fmt: skip
        print("|---:|---:|---:|---:|---:|---:|---:|---:|")
        for factor in (int(v) for v in args.downsample.split(",")):
            camera = camera_model.kinect(factor)
            renderer = Renderer(scene.client, camera)
            times = {"bare": [], True: [], False: []}
            errors = {"object": [], "hand": []}
            for repeat in range(args.repeats):
                spent = {"bare": 0.0, True: 0.0, False: 0.0}
                for tick in ticks:
                    scene.apply(result.joint_names, result.joints[tick], "sphere",
                                (result.object_positions[tick], result.object_orientations[tick]))  # fmt: skip
                    world = {"object": result.object_positions[tick], "hand": np.asarray(result.hand[tick])}
                    for vp in VIEWPOINTS_DEG:
                        pose, in_observer = scene.camera_poses(vp)  # viewpoint 0 rides on the actor's head
                        start = time.perf_counter()
                        renderer.render_raw(pose)
                        spent["bare"] += time.perf_counter() - start
                        for model in (True, False):
                            start = time.perf_counter()
                            image = renderer.render(pose)
                            found = detect(image.rgb, image.depth, camera, in_observer, targets[model])
                            spent[model] += time.perf_counter() - start
                            if model and repeat == 0:
                                for name in errors:
                                    truth = scene.geometry.world_to_observer(world[name][None], vp)[0]
                                    errors[name].append(np.linalg.norm(found[name].position - truth) * 100)
                for key, value in spent.items():
                    times[key].append(value / (len(ticks) * len(VIEWPOINTS_DEG)))
            bare, full, blob = (np.median(times[k]) * 1000 for k in ("bare", True, False))
            obj, hand = np.array(errors["object"]), np.array(errors["hand"])
            mark = " (default)" if factor == camera_model.DEFAULT_DOWNSAMPLE else ""
            print(f"| {factor}{mark} | {camera.width}x{camera.height} | {bare:.2f} | {full:.2f} | {full / bare:.2f} | "
                  f"{blob / bare:.2f} | {np.nanmean(obj):.2f}, {np.nanmax(obj):.2f} | {np.nanmean(hand):.2f}, "
                  f"{np.nanmax(hand):.2f}; {np.mean(np.isfinite(hand)):.2f} |")  # fmt: skip
        detector_costs(scene, result, ticks, args.repeats)


def detector_costs(scene: SimScene, result, ticks: tuple[int, ...], repeats: int) -> None:
    """Print the detection alone, ms per view (median over ``repeats``), of each perception mode on the same
    rendered Kinect-profile frames of ``ticks``, at the default resolution."""
    camera = camera_model.kinect(camera_model.DEFAULT_DOWNSAMPLE)
    renderer = Renderer(scene.client, camera)
    frames = []
    for tick in ticks:
        scene.apply(result.joint_names, result.joints[tick], "sphere",
                    (result.object_positions[tick], result.object_orientations[tick]))  # fmt: skip
        for vp in VIEWPOINTS_DEG:
            pose, in_observer = scene.camera_poses(vp)
            image = renderer.render(pose)
            frames.append((image.rgb, measure(image.depth, camera, "kinect", sensor_rng(0, 1, tick, vp)), in_observer))
    costs = {}
    for perception in PERCEPTIONS:
        detector = ObserverDetector("multi", perception)
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            for n, (rgb, depth, in_observer) in enumerate(frames):
                detector.detect(rgb, depth, camera, in_observer, 0.1 * n, 1, "sphere")
            times.append((time.perf_counter() - start) / len(frames))
        costs[perception] = float(np.median(times)) * 1000
    print(f"detection alone at {camera.width}x{camera.height}, kinect sensor, ms per view: "
          + ", ".join(f"{perception} {ms:.2f}" for perception, ms in costs.items()))  # fmt: skip


if __name__ == "__main__":
    main()
