"""Camera model, renderer and colour-blob detector on synthetic scenes with known answers."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from af_perception.camera import kinect
from af_perception.detector import GREEN_BANDS, RED_BANDS, Target, detect
from af_perception.geometry import Pose, rotation_z
from af_perception.messages import camera_from_info, camera_info, image_to_numpy, numpy_to_image
from af_perception.render import Renderer
from af_perception.shapes import ShapePrior
from af_sim import bullet
from af_sim.bullet import pybullet
from helpers import SPHERE, SPHERE_RADIUS, detector_scene, pitched_camera

RADIUS = SPHERE_RADIUS
CAMERA = pitched_camera()
TARGETS = (Target("hand", GREEN_BANDS), Target("object", RED_BANDS, ShapePrior("sphere", RADIUS)))


@pytest.fixture(scope="module")
def scene():
    with detector_scene() as client:
        yield client


def test_projection_round_trip():
    camera = kinect(2)
    points = np.array([[0.1, -0.05, 0.8], [-0.2, 0.1, 1.5], [0.0, 0.0, 0.5]])
    uv = camera.project(points)
    assert np.allclose(camera.back_project(uv[:, 0], uv[:, 1], points[:, 2]), points)
    assert np.allclose(camera.project(np.array([[0, 0, 1.0]])), [[camera.cx, camera.cy]])
    # 57 x 43 degrees: the image edges are at the half angles.
    assert math.isclose(math.degrees(2 * math.atan(camera.width / 2 / camera.fx)), 57.0)
    assert math.isclose(math.degrees(2 * math.atan(camera.height / 2 / camera.fy)), 43.0)


def test_rendered_sphere_found_within_5_mm(scene):
    camera = kinect(2)
    image = Renderer(scene, camera).render(CAMERA)
    found = detect(image.rgb, image.depth, camera, CAMERA, TARGETS)
    assert found["object"].visible and found["object"].pixels > 100
    assert np.linalg.norm(found["object"].position - SPHERE) < 0.005
    # Its pixel centroid is where the camera model projects the centre.
    centre_optical = (SPHERE - CAMERA.position) @ CAMERA.rotation
    assert np.allclose(found["object"].centroid, camera.project(centre_optical)[0], atol=1.0)
    assert found["hand"].visible


@pytest.mark.parametrize("downsample", [1, 4, 8])
def test_rendered_surfaces_land_on_the_pixels_the_camera_model_projects(scene, downsample):
    # The renderer's pixel sampling convention and the camera model must agree to a fraction of a pixel: half a
    # pixel is 2.3 mm at 0.7 m in the default image, on every detection.
    camera = kinect(downsample)
    image = Renderer(scene, camera).render(CAMERA)
    found = detect(image.rgb, image.depth, camera, CAMERA, TARGETS)
    centre_optical = (SPHERE - CAMERA.position) @ CAMERA.rotation
    offset = np.asarray(found["object"].centroid) - camera.project(centre_optical)[0]
    assert np.all(np.abs(offset) < 0.15), offset  # a disc's centroid: quantisation of its edge pixels only


def test_metric_depth_matches_geometry(scene):
    camera = kinect(4)
    image = Renderer(scene, camera).render(CAMERA)
    centre_optical = (SPHERE - CAMERA.position) @ CAMERA.rotation
    u, v = np.round(camera.project(centre_optical)[0]).astype(int)
    ray = camera.back_project([u], [v], [1.0])[0]
    ray /= np.linalg.norm(ray)
    # Front surface of the sphere along the pixel's ray, then its z in the optical frame.
    b = ray @ centre_optical
    distance = b - math.sqrt(b * b - (centre_optical @ centre_optical - RADIUS**2))
    assert abs(image.depth[v, u] - distance * ray[2]) < 0.002
    assert np.isinf(image.depth[0, 0]) or image.depth[0, 0] > 0


def test_empty_image_is_not_visible():
    camera = kinect(4)
    rgb = np.full((camera.height, camera.width, 3), 200, np.uint8)
    depth = np.full((camera.height, camera.width), 1.0, np.float32)
    for result in detect(rgb, depth, camera, CAMERA, TARGETS).values():
        assert not result.visible and result.pixels == 0 and np.isnan(result.position).all()


def _blob_image(camera, u0, v0, size, depth_value=1.0):
    rgb = np.full((camera.height, camera.width, 3), 200, np.uint8)
    depth = np.full((camera.height, camera.width), np.inf, np.float32)
    rgb[v0 : v0 + size, u0 : u0 + size] = (220, 10, 10)
    depth[v0 : v0 + size, u0 : u0 + size] = depth_value
    return rgb, depth


def test_blob_at_the_border_is_found_where_it_is():
    camera = kinect(4)
    optical = Pose(np.zeros(3), np.eye(3))
    rgb, depth = _blob_image(camera, camera.width - 4, 0, 8)  # 4 x 8 pixels in the top right corner
    found = detect(rgb, depth, camera, optical, (Target("object", RED_BANDS),))["object"]
    assert found.visible and found.pixels == 32
    assert np.allclose(found.centroid, (camera.width - 2.5, 3.5))
    expected = camera.back_project([camera.width - 2.5], [3.5], [1.0])[0]
    assert np.linalg.norm(found.position - expected) < 0.01


def test_nan_and_inf_depth_pixels_are_ignored():
    camera = kinect(4)
    optical = Pose(np.zeros(3), np.eye(3))
    rgb, depth = _blob_image(camera, 40, 30, 10, depth_value=0.8)
    depth[30:35, 40:50] = np.nan
    depth[35, 40:50] = np.inf
    depth[36, 40:50] = -np.inf
    found = detect(rgb, depth, camera, optical, (Target("object", RED_BANDS),))["object"]
    assert found.visible and np.isfinite(found.position).all()
    assert abs(found.position[2] - 0.8) < 1e-6
    depth[30:40, 40:50] = np.nan
    unseen = detect(rgb, depth, camera, optical, (Target("object", RED_BANDS),))["object"]
    assert not unseen.visible and unseen.pixels == 100 and np.isnan(unseen.position).all()


def test_size_mismatch_is_a_clear_error():
    camera = kinect(4)
    rgb = np.zeros((camera.height, camera.width, 3), np.uint8)
    with pytest.raises(ValueError, match="differ in size"):
        detect(rgb, np.zeros((10, 10), np.float32), camera, CAMERA, TARGETS)


@settings(max_examples=25, deadline=None)
@given(st.floats(-180, 180), st.floats(0.5, 3.0), st.floats(-0.3, 0.3))
def test_sphere_fit_recovers_centre_from_any_visible_cap(yaw, distance, elevation):
    from af_perception.shapes import centre_estimate

    rng = np.random.default_rng(0)
    direction = rotation_z(yaw) @ np.array([math.cos(elevation), 0, math.sin(elevation)])
    centre = direction * distance
    normals = rng.normal(size=(400, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    points = centre + RADIUS * normals
    visible = points[(normals @ -direction) > 0.3]  # the cap facing the camera at the origin
    assert np.linalg.norm(centre_estimate(visible, ShapePrior("sphere", RADIUS)) - centre) < 1e-4


def test_image_conversions_round_trip():
    from builtin_interfaces.msg import Time

    rgb = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)
    depth = np.linspace(0.5, 2.0, 20, dtype=np.float32).reshape(4, 5)
    stamp = Time(sec=3, nanosec=7)
    msg = numpy_to_image(rgb, "rgb8", stamp, "observer_0_optical")
    assert (msg.width, msg.height, msg.step, msg.header.frame_id) == (5, 4, 15, "observer_0_optical")
    assert np.array_equal(image_to_numpy(msg), rgb)
    assert np.array_equal(image_to_numpy(numpy_to_image(depth, "32FC1", stamp, "f")), depth)
    bad = numpy_to_image(rgb, "rgb8", stamp, "f")
    bad.encoding = "yuv422"
    with pytest.raises(ValueError, match="unsupported image encoding 'yuv422'"):
        image_to_numpy(bad)
    camera = kinect(8)
    assert camera_from_info(camera_info(camera, stamp, "f")) == camera


def test_object_memory_recalls_the_last_visible_position_for_its_age():
    from af_perception.detection import Detection
    from af_perception.detector import ObjectMemory

    memory = ObjectMemory(max_age_s=2.0)
    assert memory.recall(0.0) is None
    memory.update(1.0, Detection(True, np.array([0.5, 0.0, 1.0]), 40, 30, (80.0, 60.0)))
    memory.update(1.5, Detection.unseen())  # not seen: the last sighting stays
    assert np.allclose(memory.recall(2.9), [0.5, 0.0, 1.0])
    assert memory.recall(3.1) is None  # too old
    assert memory.recall(0.5) is None  # before it was seen (a clock that went back)
    memory.forget()
    assert memory.recall(1.5) is None


LYING = np.array([0.55, 0.0, 1.0289])  # a cylinder lying across the view (axis along y) on the plane at z = 1
LENGTH = 0.13
PARKED = (5.0, 5.0, -5.0)


@pytest.fixture(scope="module")
def lying_scene():
    """A grey plane, a red cylinder lying at LYING with its axis along y, and two green boxes (parked)."""
    client = bullet.connect(pybullet.DIRECT)

    def body(shape, position, rgba, orientation=(0, 0, 0, 1), **size):
        visual = pybullet.createVisualShape(shape, rgbaColor=rgba, physicsClientId=client, **size)
        return pybullet.createMultiBody(0, -1, visual, list(position), orientation, physicsClientId=client)

    body(pybullet.GEOM_BOX, (0.5, 0, 0.99), (0.6, 0.6, 0.6, 1), halfExtents=(1, 1, 0.01))
    across = pybullet.getQuaternionFromEuler((math.pi / 2, 0, 0))
    body(pybullet.GEOM_CYLINDER, LYING, (0.85, 0, 0, 1), across, radius=RADIUS, length=LENGTH)
    boxes = [body(pybullet.GEOM_BOX, PARKED, (0, 0.8, 0, 1), halfExtents=(0.02, 0.03, 0.05)) for _ in range(2)]
    yield client, boxes
    pybullet.disconnect(client)


def _lying_cylinder(lying_scene, box_positions, camera_pose=CAMERA):
    client, boxes = lying_scene
    for box, position in zip(boxes, [*box_positions, PARKED, PARKED], strict=False):
        pybullet.resetBasePositionAndOrientation(box, position, (0, 0, 0, 1), physicsClientId=client)
    camera = kinect(4)
    image = Renderer(client, camera).render(camera_pose)
    target = Target("object", RED_BANDS, ShapePrior("horizontal_cylinder", RADIUS, LENGTH))
    return detect(image.rgb, image.depth, camera, camera_pose, (target,))["object"]


def test_a_cylinder_cut_off_at_one_end_is_placed_from_the_end_that_is_seen(lying_scene):
    whole = _lying_cylinder(lying_scene, [])
    assert whole.visible and np.linalg.norm(whole.position - LYING) < 0.005
    # A green block stands in front of the cylinder's +y half: the middle of what is seen is 3-4 cm off.
    cut = _lying_cylinder(lying_scene, [LYING + [-0.08, 0.05, 0.03]])
    assert cut.visible and np.linalg.norm(cut.position - LYING) < 0.01, cut.position - LYING
    # The image border cuts it instead: the camera turned so that the +y end leaves the view.
    turned = Pose(CAMERA.position, rotation_z(28.0) @ CAMERA.rotation)
    bordered = _lying_cylinder(lying_scene, [], turned)
    assert bordered.visible and np.linalg.norm(bordered.position - LYING) < 0.01, bordered.position - LYING


def test_a_cylinder_cut_off_at_both_ends_is_not_placed(lying_scene):
    # Two blocks hide both ends: the red middle could belong to the cylinder anywhere along its axis.
    both = _lying_cylinder(lying_scene, [LYING + [-0.06, 0.055, 0.03], LYING + [-0.06, -0.055, 0.03]])
    assert both.pixels > 0 and not both.visible and both.status == "occluded"
    assert np.isnan(both.position).all()
