"""Perception of real simulated trials: observer geometry, the sim source and the depth detector against af_sim."""

import numpy as np
import pytest

from af_core.topics import VIEWPOINTS_DEG
from af_frame.observers import to_observer_frame
from af_perception.pipeline import perceive_trial
from af_perception.scene import SimScene, viewpoint_pivot

VIEWPOINTS = (0, 90, 180, -120)


@pytest.fixture(scope="module")
def scene():
    with SimScene() as scene:
        yield scene


@pytest.fixture(scope="module")
def trials():
    from af_sim.trial import TrialRunner, make_trial_spec

    with TrialRunner() as runner:
        yield {
            obj: runner.run(make_trial_spec("bring_left", obj, study="multi", setting="fixed", angle_deg=-70, seed=3))
            for obj in ("sphere", "vertical_cylinder", "horizontal_cylinder")
        }


class _Slice:
    """One sample of a trial result, with the attributes perceive_trial reads."""

    def __init__(self, result, index):
        self.spec, self.joint_names = result.spec, result.joint_names
        for name in ("hand", "object_positions", "object_orientations", "joints"):
            setattr(self, name, getattr(result, name)[index : index + 1])


def test_viewpoints_rotate_the_head_camera_about_the_pivot(scene):
    geometry = scene.geometry
    for vp in (30, -90, 180):
        pose = geometry.camera_pose(vp)
        # Same height and distance from the pivot's vertical line, heading turned by vp.
        assert np.isclose(pose.position[2], geometry.head_camera.position[2])
        offset, head = (pose.position - viewpoint_pivot())[:2], (geometry.head_camera.position - viewpoint_pivot())[:2]
        assert np.isclose(np.linalg.norm(offset), np.linalg.norm(head))
        heading = np.degrees(np.arctan2(pose.rotation[1, 2], pose.rotation[0, 2]))
        assert abs((heading - vp + 180) % 360 - 180) < 0.01  # the URDF stores angles to 6 digits
        # The camera sits in the observer's frame where the head camera sits in the world.
        assert np.allclose(geometry.world_to_observer(pose.position[None], vp)[0], geometry.head_camera.position)


@pytest.mark.parametrize(
    "study, setting, pivot", [("single", None, 0.47), ("multi", "fixed", 0.516), ("multi", "variable", 0.47)]
)
def test_observers_turn_about_where_the_study_sets_its_objects(study, setting, pivot):
    with SimScene(study, setting) as own:
        assert np.allclose(own.geometry.pivot, [pivot, 0.0, own.geometry.pivot[2]]), (study, setting)
    with pytest.raises(ValueError, match="unknown setting 'mixed'"):
        SimScene("multi", "mixed")


@pytest.mark.parametrize("study, setting", [("single", None), ("multi", "variable")])
def test_every_observer_sees_the_hand_before_a_push_enters_the_vicinity(study, setting):
    # The entry velocity needs the sample before the entry. About the multi study's fixed position, 4.6 cm
    # behind these objects, that sample of a push lay off the top of six of the twelve images.
    from af_frame import vicinity_entry
    from af_sim.trial import TrialRunner, make_trial_spec

    spec = make_trial_spec("push", "vertical_cylinder", study=study, setting=setting, angle_deg=-90, position=(0.47, 0))
    with TrialRunner() as runner:
        result = runner.run(spec)
    before = vicinity_entry(np.asarray(result.hand), np.asarray(spec.object_position)) - 1
    with SimScene(study, setting) as own:
        views = perceive_trial(own, _Slice(result, before), VIEWPOINTS_DEG, source="depth")
    assert [vp for vp, view in views.items() if not view.hand_visible[0]] == []
    # Cut by the image border there, the hand is placed within 4 cm (0.2-0.5 cm once wholly in view).
    assert max(view.errors("hand")[0] for view in views.values()) < 0.05


def test_sim_source_is_af_frame_observer_transform(scene, trials):
    result = trials["sphere"]
    views = perceive_trial(scene, result, VIEWPOINTS, source="sim")
    for vp, view in views.items():
        assert np.allclose(view.hand, to_observer_frame(result.hand, vp, viewpoint_pivot()))
        assert view.hand_visible.all() and (view.hand_pixels == 0).all()


@pytest.mark.parametrize("obj", ["sphere", "vertical_cylinder", "horizontal_cylinder"])
def test_depth_object_within_1_cm_from_several_viewpoints(scene, trials, obj):
    result = trials[obj]
    views = perceive_trial(scene, _Slice(result, 0), VIEWPOINTS, source="depth")
    for vp, view in views.items():
        assert view.object_visible[0], (obj, vp)
        assert view.errors("object")[0] < 0.01, (obj, vp, view.errors("object")[0])


def test_depth_gripper_within_1_cm_near_the_object_from_every_viewpoint(scene, trials):
    # Samples 6-10: the hand 28 cm to 8 cm from the sphere, closing in to grasp it. From viewpoint 0, the actor's
    # own head camera, the forearm hides most of the gripper: the wrist sphere is what places it.
    result = trials["sphere"]
    errors = {vp: [] for vp in VIEWPOINTS_DEG}
    for index in range(6, 11):
        for vp, view in perceive_trial(scene, _Slice(result, index), VIEWPOINTS_DEG, source="depth").items():
            errors[vp].append(view.errors("hand")[0] if view.hand_visible[0] else np.nan)
    for vp, values in errors.items():
        values = np.array(values)
        assert np.count_nonzero(np.isfinite(values)) >= 4, (vp, values)
        assert np.nanmean(values) < 0.01, (vp, values)


def test_only_the_shown_object_is_in_view(scene, trials):
    # af_sim parks the other objects behind the robot, in view of the far observers; the mirror scene hides them.
    import cv2

    from af_perception.camera import kinect
    from af_perception.detector import RED_BANDS, hsv_mask
    from af_perception.render import Renderer

    result = trials["sphere"]
    scene.apply(
        result.joint_names, result.joints[0], "sphere", (result.object_positions[0], result.object_orientations[0])
    )
    camera = kinect()
    renderer = Renderer(scene.client, camera)
    for vp in VIEWPOINTS_DEG:
        image = renderer.render(scene.geometry.camera_pose(vp))
        red = hsv_mask(cv2.cvtColor(image.rgb, cv2.COLOR_RGB2HSV), RED_BANDS) > 0
        sphere = scene.geometry.world_to_observer(result.object_positions[0][None], vp)[0]
        optical = (
            sphere - scene.geometry.optical_in_observer().position
        ) @ scene.geometry.optical_in_observer().rotation
        assert red.any(), vp
        assert np.all(np.abs(image.depth[red] - optical[2]) < 0.1), vp


def test_a_hidden_objects_last_position_keeps_the_idle_hand_from_being_taken(scene):
    # The end of a bring-to-mouth seen from -120 deg: the acting hand and the object have gone out of view and
    # the only green in the image is the idle hand, 80 cm from either.
    from af_perception.camera import kinect
    from af_perception.detector import detect
    from af_perception.observer_detector import ObserverDetector
    from af_perception.render import Renderer
    from af_sim.trial import TrialRunner, make_trial_spec

    spec = make_trial_spec("bring_to_mouth", "horizontal_cylinder", study="multi", setting="fixed", seed=1)
    with TrialRunner() as runner:
        result = runner.run(spec)
    camera, vp = kinect(), -120
    renderer, in_observer = Renderer(scene.client, camera), scene.geometry.optical_in_observer()
    targets = ObserverDetector("multi").targets("horizontal_cylinder")
    found = {}
    for tick in (18, 19):
        scene.apply(
            result.joint_names, result.joints[tick], spec.object_type,
            (result.object_positions[tick], result.object_orientations[tick]),
        )  # fmt: skip
        image = renderer.render(scene.geometry.camera_pose(vp))
        found[tick] = detect(image.rgb, image.depth, camera, in_observer, targets)
        if tick == 19:
            remembered = found[18]["object"].position
            found["memory"] = detect(image.rgb, image.depth, camera, in_observer, targets, last_object=remembered)
    assert found[18]["object"].visible and not found[19]["object"].visible
    hand_truth = scene.geometry.world_to_observer(np.asarray(result.hand)[19][None], vp)[0]
    assert found[19]["hand"].visible, "without the memory the idle hand is the only gripper in view"
    assert np.linalg.norm(found[19]["hand"].position - hand_truth) > 0.5
    assert not found["memory"]["hand"].visible and found["memory"]["hand"].status == "ambiguous"


def test_the_actors_camera_rides_on_its_head_and_sees_its_hand_through_the_grasp(scene):
    # A move-away of the sphere approached from the robot's side (-74 deg): the torso pitches and turns, and a
    # camera left at the head's start pose looks at the back of the robot's head from mid-reach on.
    from af_sim.trial import TrialRunner, make_trial_spec

    with TrialRunner() as runner:
        result = runner.run(make_trial_spec("move_away", "sphere", study="multi", setting="fixed", seed=68))
    riding = perceive_trial(scene, result, [0])[0]
    fixed = perceive_trial(scene, result, [0], follow_head=False)[0]
    grasp = slice(9, 14)  # the hand within 12 cm of the sphere, closing on it
    assert riding.hand_visible[grasp].all(), riding.hand_visible
    assert fixed.hand_visible[grasp].sum() <= 1, fixed.hand_visible
    assert np.nanmax(riding.errors("hand")[grasp]) < 0.01
    # The head moved: the poses differ from the fixed one, and the detections stay in the world frame.
    in_world, in_observer = scene.camera_poses(0)
    assert np.linalg.norm(in_world.position - scene.geometry.camera_pose(0).position) > 0.05
    assert in_world is in_observer


def test_af_perceive_prints_every_asked_viewpoint_and_names_bad_input():
    import json
    import subprocess
    import sys
    from pathlib import Path

    af = [str(Path(sys.executable).parent / "af"), "perceive"]
    args = ["push", "vertical_cylinder", "--study", "single", "--angle", "-90", "--viewpoints", "180,-90", "--json"]
    done = subprocess.run([*af, *args], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert set(result["viewpoints"]) == {"180", "-90"} and result["study"] == "single"
    assert (result["perception"], result["sensor"]) == ("model", "kinect")  # the defaults
    for view in result["viewpoints"].values():
        assert len(view["hand_visible"]) == len(result["stamps"]) and view["source"] == "depth"
        assert sum(view["hand_visible"][:4]) >= 2  # seen before the vicinity entry (sample 3), about the right pivot
    bad = subprocess.run([*af, "wave", "sphere", "--json"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "unknown action 'wave'" in bad.stderr, bad.stderr
