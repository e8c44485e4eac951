"""Benchmark: what one observer view costs to render with each of pybullet's ways of making an image here.

The scene is the camera nodes' (``af_perception.scene.SimScene``: robot, table and object) at five ticks of a
recorded-like trial, seen from all twelve observers at the cameras' default size. Each way is timed on the same
views, in one process, and compared with the TinyRenderer the camera nodes use (its figure is the baseline of the
ratios); where a way gives a depth image, its depth is compared with the baseline's on the pixels both hit.

- ``tiny``: TinyRenderer (CPU), shadows off, no segmentation mask: what ``af_perception.render`` does.
- ``tiny+mask``: the same with the segmentation mask, which the detector does not need.
- ``egl``: the EGL plug-in (OpenGL without a display; on a machine without a GPU, Mesa's software rasteriser),
  where it loads.
- ``rays``: ``rayTestBatch`` through every pixel (depth and the hit body only: no colour image).

    .venv/bin/python bench/bench_render.py [--repeats 3] [--downsample 4]
"""

from __future__ import annotations

import argparse
import pkgutil
import time

import numpy as np

from af_core.topics import VIEWPOINTS_DEG
from af_perception import camera as camera_model
from af_perception.camera import gl_view
from af_perception.render import Renderer
from af_perception.scene import SimScene
from af_sim.bullet import pybullet, quiet
from af_sim.trial import TrialRunner, make_trial_spec

TICKS = (4, 6, 8, 12, 16)
RAY_BATCH = 8192
"""Rays per rayTestBatch call (its limit, MAX_RAY_INTERSECTION_BATCH_SIZE, returned one hit fewer here)."""


def pixel_rays(camera: camera_model.CameraModel, pose) -> tuple[np.ndarray, np.ndarray]:
    """Ray starts and ends (H*W, 3) in the world through every pixel centre of ``camera`` at the optical-frame
    ``pose``, from the near to the far plane along the optical axis."""
    u, v = np.meshgrid(np.arange(camera.width) + 0.5, np.arange(camera.height) + 0.5)
    directions = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], -1)
    directions = directions.reshape(-1, 3)
    world = directions @ np.asarray(pose.rotation, dtype=float).T
    origin = np.asarray(pose.position, dtype=float)
    return origin + camera.near * world, origin + camera.far * world


def ray_depth(client: int, camera: camera_model.CameraModel, pose) -> np.ndarray:
    """Depth along the optical axis (H, W), metres (+inf where no ray hit), by batch ray casting."""
    starts, ends = pixel_rays(camera, pose)
    depth = np.full(len(starts), np.inf)
    for first in range(0, len(starts), RAY_BATCH):
        chunk = slice(first, first + RAY_BATCH)
        hits = pybullet.rayTestBatch(starts[chunk].tolist(), ends[chunk].tolist(), physicsClientId=client)
        fraction = np.array([hit[2] if hit[0] >= 0 else np.nan for hit in hits])
        found = np.isfinite(fraction)
        depth[chunk][found] = camera.near + fraction[found] * (camera.far - camera.near)
    return depth.reshape(camera.height, camera.width)


def measure(scene: SimScene, renderer: Renderer, result, ways: dict, repeats: int) -> tuple[dict, dict]:
    """Seconds per view of each of ``ways`` (median over ``repeats``) and, per view, the median absolute depth
    difference (mm) to the camera nodes' renderer on the pixels both hit (NaN where none are)."""
    spent = {name: [] for name in ways}
    depth_error = {name: [] for name in ways if name != "tiny"}
    for repeat in range(repeats):
        totals = dict.fromkeys(ways, 0.0)
        for tick in TICKS:
            scene.apply(result.joint_names, result.joints[tick], "sphere",
                        (result.object_positions[tick], result.object_orientations[tick]))  # fmt: skip
            for vp in VIEWPOINTS_DEG:
                pose, _ = scene.camera_poses(vp)
                baseline = renderer.render(pose).depth
                for name, way in ways.items():
                    began = time.perf_counter()
                    out = way(pose)
                    totals[name] += time.perf_counter() - began
                    if repeat == 0 and name in depth_error and isinstance(out, np.ndarray):
                        both = np.isfinite(baseline) & np.isfinite(out)
                        difference = np.abs(out[both] - baseline[both])
                        depth_error[name].append(np.median(difference) * 1000 if both.any() else np.nan)
        for name in ways:
            spent[name].append(totals[name] / (len(TICKS) * len(VIEWPOINTS_DEG)))
    return spent, depth_error


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--downsample", type=int, default=camera_model.DEFAULT_DOWNSAMPLE)
    args = parser.parse_args()
    with TrialRunner() as runner:
        result = runner.run(make_trial_spec("bring_left", "sphere", study="multi", setting="fixed", seed=1))
    camera = camera_model.kinect(args.downsample)
    with SimScene() as scene:
        renderer = Renderer(scene.client, camera)
        projection = camera.gl_projection()

        def image(renderer_kind: int, flags: int):
            return lambda pose: pybullet.getCameraImage(
                camera.width, camera.height, viewMatrix=gl_view(pose), projectionMatrix=projection, shadow=0,
                renderer=renderer_kind, flags=flags, physicsClientId=scene.client)  # fmt: skip

        def egl_depth(pose) -> np.ndarray:
            buffer = image(pybullet.ER_BULLET_HARDWARE_OPENGL, pybullet.ER_NO_SEGMENTATION_MASK)(pose)[3]
            return camera.metric_depth(np.reshape(buffer, (camera.height, camera.width)))

        ways = {
            "tiny": lambda pose: renderer.render(pose).depth,
            "tiny+mask": image(pybullet.ER_TINY_RENDERER, 0),
            "rays": lambda pose: ray_depth(scene.client, camera, pose),
        }
        spent, depth_error = measure(scene, renderer, result, ways, args.repeats)
        egl = pkgutil.get_loader("eglRenderer")
        egl_state = "not installed"
        if egl is not None:
            with quiet():  # the plug-in prints its OpenGL details
                loaded = pybullet.loadPlugin(egl.get_filename(), "_eglRendererPlugin", physicsClientId=scene.client)
                if loaded >= 0:
                    egl_spent, egl_error = measure(scene, renderer, result, {"egl": egl_depth}, args.repeats)
            egl_state = "failed to load"
            if loaded >= 0:
                blank = not egl_error["egl"] or not np.isfinite(egl_error["egl"]).any()
                egl_state = "loaded, but its images are blank (no OpenGL device here)" if blank else "loaded"
                spent.update(egl_spent)
                depth_error.update(egl_error)
    print(f"{camera.width}x{camera.height}, 12 views x {len(TICKS)} ticks, {args.repeats} repeats; "
          f"EGL plug-in {egl_state}")  # fmt: skip
    print("| way | ms per view (median) | ratio to tiny | depth vs tiny, median abs. difference (mm) |")
    print("|---|---:|---:|---:|")
    base = float(np.median(spent["tiny"]))
    for name in spent:
        ms = float(np.median(spent[name])) * 1000
        errors = np.asarray(depth_error.get(name, []), dtype=float)
        error = f"{np.nanmedian(errors):.1f}" if np.isfinite(errors).any() else "-"
        print(f"| {name} | {ms:.2f} | {ms / 1000 / base:.2f} | {error} |")


if __name__ == "__main__":
    main()
