"""Benchmark: render + detect all twelve observer views of one simulated tick, against the bare pybullet render.

Prints milliseconds per view for both and their ratio (target: render+detect at most 1.3x the bare render at the
default resolution), and the object error per down-sampling factor (the error-versus-cost table of
docs/perception.md). No ROS involved.

    .venv/bin/python bench/bench_perception.py [--repeats 5] [--downsample 1,2,4,8]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from af_core.topics import VIEWPOINTS_DEG
from af_perception import camera as camera_model
from af_perception.detector import GREEN_BANDS, RED_BANDS, Target, detect
from af_perception.gripper import GripperModel
from af_perception.render import Renderer
from af_perception.scene import SimScene, object_prior
from af_sim.trial import TrialRunner, make_trial_spec


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--downsample", default="1,2,4,8")
    args = parser.parse_args()
    with TrialRunner() as runner:
        result = runner.run(make_trial_spec("bring_left", "sphere", study="multi", setting="fixed", seed=1))
    tick = 6  # hand near the object, both in most views
    with SimScene() as scene:
        scene.apply(result.joint_names, result.joints[tick], "sphere",
                    (result.object_positions[tick], result.object_orientations[tick]))  # fmt: skip
        poses = [scene.geometry.camera_pose(vp) for vp in VIEWPOINTS_DEG]
        in_observer = scene.geometry.optical_in_observer()
        truth = [scene.geometry.world_to_observer(result.object_positions[tick][None], vp)[0] for vp in VIEWPOINTS_DEG]
        targets = (
            Target("hand", GREEN_BANDS, gripper=GripperModel()),
            Target("object", RED_BANDS, object_prior("sphere")),
        )
        print(f"12 views of one tick, {args.repeats} repeats; ms per view (median over repeats)")
        print("| downsample | image | bare render ms | render+detect ms | ratio | object error cm (mean, max) |")
        print("|---:|---:|---:|---:|---:|---:|")
        for factor in (int(v) for v in args.downsample.split(",")):
            camera = camera_model.kinect(factor)
            renderer = Renderer(scene.client, camera)
            bare, full, errors = [], [], []
            for _ in range(args.repeats):
                start = time.perf_counter()
                for pose in poses:
                    renderer.render_raw(pose)
                bare.append((time.perf_counter() - start) / len(poses))
                start = time.perf_counter()
                found = []
                for pose in poses:
                    image = renderer.render(pose)
                    found.append(detect(image.rgb, image.depth, camera, in_observer, targets)["object"])
                full.append((time.perf_counter() - start) / len(poses))
                errors = [np.linalg.norm(f.position - t) * 100 for f, t in zip(found, truth, strict=True)]
            b, f = np.median(bare) * 1000, np.median(full) * 1000
            mark = " (default)" if factor == camera_model.DEFAULT_DOWNSAMPLE else ""
            print(f"| {factor}{mark} | {camera.width}x{camera.height} | {b:.2f} | {f:.2f} | {f / b:.2f} | "
                  f"{np.nanmean(errors):.2f}, {np.nanmax(errors):.2f} |")  # fmt: skip


if __name__ == "__main__":
    main()
