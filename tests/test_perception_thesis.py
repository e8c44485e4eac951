"""The thesis's detector: the closest visible point of each colour blob on images down-sampled to 80 x 60, and its
placeholder for what it does not see (the origin, fed on like a position)."""

import cv2
import numpy as np
import pytest

from af_perception.camera import kinect
from af_perception.detector import GREEN_BANDS, RED_BANDS, Target, hsv_mask
from af_perception.errors import table_from_messages
from af_perception.geometry import Pose, rotation_z
from af_perception.messages import detection_message
from af_perception.render import Renderer
from af_perception.shapes import ShapePrior
from af_perception.thesis_detector import PLACEHOLDER_STATUS, detect_thesis, find_blobs, subsample, thesis_step
from helpers import SPHERE, SPHERE_RADIUS, detector_scene, pitched_camera

RADIUS = SPHERE_RADIUS
CAMERA = pitched_camera()
# Priors and hand models are the model detector's: the thesis detector must not use them.
TARGETS = (Target("hand", GREEN_BANDS), Target("object", RED_BANDS, ShapePrior("sphere", RADIUS)))


@pytest.fixture(scope="module")
def scene():
    """Two green boxes of different sizes: two green blobs."""
    with detector_scene(second_hand=True) as client:
        yield client


def _closest_surface_points(client, bands) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per blob of ``bands`` at full resolution (640 x 480): (its pixel centroid scaled to 80 x 60, its point
    nearest the camera in the world frame): the reference the down-sampled detector must come within a pixel of."""
    camera = kinect(1)
    image = Renderer(client, camera).render(CAMERA)
    count, labels = cv2.connectedComponents(hsv_mask(cv2.cvtColor(image.rgb, cv2.COLOR_RGB2HSV), bands))
    found = []
    for k in range(1, count):
        rows, cols = np.nonzero(labels == k)
        points = camera.back_project(cols, rows, image.depth[rows, cols])
        nearest = points[np.argmin(np.linalg.norm(points, axis=1))]
        found.append((np.array([cols.mean(), rows.mean()]) / 8, CAMERA.rotation @ nearest + CAMERA.position))
    return found


def _footprint(point: np.ndarray) -> float:
    """One 80 x 60 pixel's width (m) at ``point``'s distance from the camera."""
    return float(np.linalg.norm(point - CAMERA.position)) / kinect(8).fx


@pytest.mark.parametrize("downsample", [1, 4, 8])
def test_each_blob_gives_its_closest_surface_point(scene, downsample):
    camera = kinect(downsample)
    image = Renderer(scene, camera).render(CAMERA)
    step = thesis_step(camera)
    assert camera.width // step == 80  # down-sampled to an eighth of the Kinect's 640 x 480, whatever arrives
    small = subsample(camera, step)
    hsv = cv2.cvtColor(np.ascontiguousarray(image.rgb[::step, ::step]), cv2.COLOR_RGB2HSV)
    for bands, expected_blobs in ((GREEN_BANDS, 2), (RED_BANDS, 1)):
        blobs = find_blobs(hsv, image.depth[::step, ::step], small, CAMERA, bands, 1)
        references = _closest_surface_points(scene, bands)
        assert len(blobs) == len(references) == expected_blobs
        for blob in blobs:
            centroid, reference = min(references, key=lambda r: np.linalg.norm(r[0] - blob.centroid))
            assert np.linalg.norm(np.asarray(blob.centroid) - centroid) < 1.0
            assert np.linalg.norm(blob.closest - reference) <= _footprint(reference), (bands, blob, reference)
    # The sphere's closest point is on the line to its centre, one radius in front of it: no shape prior.
    found = detect_thesis(image.rgb, image.depth, camera, CAMERA, TARGETS)
    towards = (CAMERA.position - SPHERE) / np.linalg.norm(CAMERA.position - SPHERE)
    assert np.linalg.norm(found["object"].position - (SPHERE + RADIUS * towards)) <= _footprint(SPHERE)
    assert np.linalg.norm(found["object"].position - SPHERE) > 0.6 * RADIUS
    # One position per colour: the largest blob's (the 4 x 6 x 8 cm box, not the 3 x 3 x 4 cm one).
    hand = found["hand"]
    assert hand.visible and hand.status == "ok" and np.linalg.norm(hand.position[:2] - [0.45, -0.12]) < 0.05


def test_unseen_targets_are_placed_at_the_origin_and_fed_on(scene):
    camera = kinect(4)
    image = Renderer(scene, camera).render(CAMERA)
    grey = np.full_like(image.rgb, 120)
    turned = Pose(np.array([2.0, -1.0, 1.3]), rotation_z(70) @ CAMERA.rotation)
    # No blob of the colour; a blob without any valid depth (NaN: a hole; -inf: too near; +inf: nothing).
    holes = image.depth.copy()
    holes[hsv_mask(cv2.cvtColor(image.rgb, cv2.COLOR_RGB2HSV), RED_BANDS) > 0] = np.nan
    for rgb, depth, pose in ((grey, image.depth, CAMERA), (image.rgb, holes, turned)):
        found = detect_thesis(rgb, depth, camera, pose, TARGETS)["object"]
        # The output frame's origin, whatever the camera pose (thesis 6.2.3), and usable downstream.
        assert np.array_equal(found.position, np.zeros(3))
        assert found.visible and found.status == PLACEHOLDER_STATUS and found.points == 0
    assert found.pixels > 0  # the blob was there, its depth was not
    for fill in (-np.inf, np.inf):
        assert detect_thesis(image.rgb, np.full_like(holes, fill), camera, CAMERA, TARGETS)["hand"].points == 0
    # Published as a position the next stages use, as the thesis's network got it ...
    msg = detection_message(None, "observer_0", 0, "depth", found, found)
    assert msg.object_visible and (msg.object.x, msg.object.y, msg.object.z) == (0.0, 0.0, 0.0)


def test_error_tables_count_the_placeholder_as_unseen():
    from af_msgs.msg import Detection, TrialEvent, WorldState
    from af_perception.geometry import ObserverGeometry

    state = WorldState(trial_id=1, tick=1)
    state.gripper_pose.position.x, state.object_pose.position.x = 0.4, 0.5
    event = TrialEvent(trial_id=1, event=TrialEvent.END, object_type="sphere", action="push")
    message = Detection(trial_id=1, tick=1, viewpoint_deg=0, source="depth", hand_visible=True, object_visible=True)
    message.hand.x = 0.41
    geometry = ObserverGeometry(CAMERA, np.array([0.5, 0.0, 1.0]))
    table = table_from_messages([state], [message], [event], geometry)
    assert table.cell(("sphere", "hand", "push", 0))[:3] == pytest.approx((1.0, 0.0, 0.0))
    assert table.cell(("sphere", "object", "push", 0))[2] == 1.0  # at the origin: the placeholder, not a 50 cm miss
