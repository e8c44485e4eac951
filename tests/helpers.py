"""What several test modules share: the interpreter for child processes, spinning until a condition holds, and
the data builders (smoke bags, reach trials and their bags, a toy predictor). Test modules import from here, never
from each other."""

from __future__ import annotations

import json
import math
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from af_core.processes import wait_until
from af_core.trial_events import END
from af_experiment.experiment import Interrupted
from af_frame import observers, windows
from af_frame.synthetic import reach_trajectory
from af_predictor.dataset import Dataset, Record
from af_predictor.kinds import rotate_about_z
from af_predictor.layout import Layout

PYTHON = sys.executable
"""The interpreter of this test run, for the node processes a test starts."""
SPIN_PERIOD_S = 0.05


def probe_node(context, name: str):
    """An rclpy node ``name`` in ``context`` and a single-threaded executor spinning it, for a test to publish,
    subscribe and spin (:func:`spin_until`) with; returns (node, executor)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    return node, executor


def spin_until(executor, predicate, timeout: float, process=None) -> bool:
    """Spin ``executor`` until ``predicate()`` holds or ``timeout`` seconds pass; returns its last value. With
    ``process`` (an :class:`af_core.processes.Child`), the test fails at once with its log when it ends."""

    def spun() -> bool:
        if process is not None:
            assert process.running(), process.log_tail()
        executor.spin_once(timeout_sec=SPIN_PERIOD_S)
        return predicate()

    return bool(predicate()) or wait_until(spun, timeout, interval=0.0)


# -- a synthetic scene for the detectors ------------------------------------------------------------------------
SPHERE_RADIUS = 0.0289
SPHERE = np.array([0.55, 0.03, 1.0289])
"""A red sphere's centre, world m."""
_PITCH = math.radians(45)
_BODY = np.array([[math.cos(_PITCH), 0, math.sin(_PITCH)], [0, 1, 0], [-math.sin(_PITCH), 0, math.cos(_PITCH)]])
_OPTICAL_IN_BODY = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]])
"""The optical frame's axes (z forward, x right, y down) in a camera body frame (x forward, y left, z up)."""


def pitched_camera():
    """An optical frame ``Pose`` 0.45 m behind and 0.47 m above :data:`SPHERE`, pitched down 45 degrees, looking
    along +x."""
    from af_perception.geometry import Pose

    return Pose(np.array([0.10, 0.0, 1.50]), _BODY @ _OPTICAL_IN_BODY)


@contextmanager
def detector_scene(second_hand: bool = False):
    """A grey table top, the red sphere at :data:`SPHERE` and a green box (with ``second_hand`` a smaller second
    one: two green blobs), in a DIRECT pybullet client of their own; yields the client."""
    from af_sim import bullet
    from af_sim.bullet import pybullet

    client = bullet.connect(pybullet.DIRECT)

    def body(shape, position, rgba, **size):
        visual = pybullet.createVisualShape(shape, rgbaColor=rgba, physicsClientId=client, **size)
        return pybullet.createMultiBody(0, -1, visual, list(position), physicsClientId=client)

    try:
        body(pybullet.GEOM_BOX, (0.5, 0, 0.99), (0.6, 0.6, 0.6, 1), halfExtents=(1, 1, 0.01))
        body(pybullet.GEOM_SPHERE, SPHERE, (0.85, 0, 0, 1), radius=SPHERE_RADIUS)
        body(pybullet.GEOM_BOX, (0.45, -0.12, 1.05), (0, 0.8, 0, 1), halfExtents=(0.02, 0.03, 0.04))
        if second_hand:
            body(pybullet.GEOM_BOX, (0.62, 0.16, 1.02), (0, 0.8, 0, 1), halfExtents=(0.015, 0.015, 0.02))
        yield client
    finally:
        pybullet.disconnect(client)


# -- bags of smoke messages ------------------------------------------------------------------------------------
def write_smoke_bag(bag: Path, count: int, period_ns: int = 1_000_000) -> None:
    """``count`` rounds of the smoke messages, one round every ``period_ns`` of log time."""
    from rclpy.serialization import serialize_message

    from af_bag.writer import BagWriter
    from af_core.messages import type_name
    from af_core.smoke import SMOKE_TOPIC_PREFIX, sample_messages

    with BagWriter(bag) as writer:
        for index in range(count):
            log_time = 1_700_000_000_000_000_000 + index * period_ns
            for name, msg in sample_messages(index, log_time).items():
                topic = f"{SMOKE_TOPIC_PREFIX}/{name}"
                writer.add_topic(topic, type_name(msg))
                writer.write(topic, serialize_message(msg), log_time)


# -- reach trials and their bags -------------------------------------------------------------------------------
OBJECT = np.array([0.47, 0.0, 1.08])
TRIALS = [("push", -80.0, (0.10, 0.02, 0.0)), ("poke", -100.0, (0.03, -0.01, -0.02))]


def trial_dicts() -> list[dict]:
    """Two reach trials (push, poke) of the single study as ``af trial`` writes them."""
    trials = []
    for trial_id, (action, angle, effect) in enumerate(TRIALS, start=1):
        hand = reach_trajectory(OBJECT, heading_deg=angle + 180.0)
        trials.append(
            {
                "trial_id": trial_id, "study": "single", "setting": "fixed", "action": action,
                "object": "vertical_cylinder", "angle_deg": angle, "sample_period": 1 / 16, "hand": hand.tolist(),
                "object_initial": OBJECT.tolist(), "object_final": (OBJECT + effect).tolist(),
            }
        )  # fmt: skip
    return trials


def write_bag(path, trials: list[dict]) -> None:
    """A bag of every observer's AF and EF windows and the END event of each of ``trials``, sim source."""
    from geometry_msgs.msg import Point, Vector3
    from rclpy.serialization import serialize_message

    from af_bag.writer import BagWriter
    from af_core import topics
    from af_msgs.msg import FrameWindow, TrialEvent

    with BagWriter(path) as bag:
        bag.add_topic(topics.TRIAL_EVENTS, "af_msgs/msg/TrialEvent")
        for k in topics.VIEWPOINTS_DEG:
            bag.add_topic(topics.observer_topic(k, "window"), "af_msgs/msg/FrameWindow")
        t = 0
        for trial in trials:
            hand, initial = np.array(trial["hand"]), np.array(trial["object_initial"])
            for k, view in observers.observer_views(hand, initial).items():
                both = windows.frame_windows(view.hand, view.obj, trial["sample_period"])
                for kind in ("af", "ef"):
                    w = getattr(both, kind)
                    msg = FrameWindow(trial_id=trial["trial_id"], viewpoint_deg=k, frame_kind=kind, source="sim")
                    msg.object_type = trial["object"]
                    msg.hand = [Point(x=x, y=y, z=z) for x, y, z in w.points]
                    msg.x_axis, msg.y_axis, msg.z_axis = (Vector3(x=a[0], y=a[1], z=a[2]) for a in w.frame.rotation)
                    t += 1
                    bag.write(topics.observer_topic(k, "window"), serialize_message(msg), t)
            end = TrialEvent(event=TrialEvent.END, trial_id=trial["trial_id"], study="single", setting="fixed")
            end.action, end.object_type, end.action_angle_deg = trial["action"], trial["object"], trial["angle_deg"]
            p = end.object_initial_pose.position
            p.x, p.y, p.z = trial["object_initial"]
            end.effect.x, end.effect.y, end.effect.z = np.subtract(trial["object_final"], trial["object_initial"])
            t += 1
            bag.write(topics.TRIAL_EVENTS, serialize_message(end), t)


# -- a toy predictor -------------------------------------------------------------------------------------------
HEIGHT = {"push": 0.065, "poke": 0.115, "move_away": 0.03, "bring_to_mouth": 0.09}
EFFECT = {
    "push": (0.12, 0.0, 0.0),
    "poke": (0.05, 0.0, -0.05),
    "move_away": (0.2, 0.0, 0.05),
    "bring_to_mouth": (-0.3, 0.0, 0.3),
}


def toy_records(trials_per_action: int = 20, viewpoints=(0,), seed: int = 0) -> list[Record]:
    """A learnable stand-in for simulated trials: the hand approaches along the action angle at an
    action-specific height; viewpoints rotate the window and effect about z (as an egocentric frame would)."""
    rng = np.random.default_rng(seed)
    records, trial_id = [], 0
    for action in HEIGHT:
        for _ in range(trials_per_action):
            trial_id += 1
            angle = rng.uniform(-110, -35)
            radius = np.linspace(0.2, 0.08, 5)[:, None]
            direction = np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle)), 0.0])
            hand = radius * direction + [0.0, 0.0, HEIGHT[action]]
            position = np.array([0.47, 0.0, 1.08]) + rng.uniform(-0.03, 0.03, 3) * [1, 1, 0]
            for viewpoint in viewpoints:
                a = np.radians(viewpoint)
                rot = np.array([[np.cos(a), np.sin(a), 0], [-np.sin(a), np.cos(a), 0], [0, 0, 1]])
                view = (hand @ rot.T, rot @ EFFECT[action])
                records.append(
                    Record(trial_id, viewpoint, "ef", "sim", action, "vertical_cylinder", *view, angle, position)
                )
    return records


def toy_model(epochs: int = 300, seeds=(7, 13, 26)):
    """A small ensemble trained on :func:`toy_records` seen from 0 and 90 degrees (a ``PredictorModel``), and its
    data set."""
    from af_predictor.dataset import build_dataset
    from af_predictor.layout import study_layout
    from af_predictor.modelfile import PredictorModel
    from af_predictor.train import TrainConfig, train_ensemble

    layout = study_layout("single")
    data = build_dataset(toy_records(viewpoints=(0, 90)), layout, "ef", "sim")
    train = data.training()
    trained = train_ensemble(train.X, train.Y, TrainConfig(epochs=epochs, batch_size=16, seeds=seeds))
    return PredictorModel.from_training(trained, layout, "ef", "sim", train.sha256(), len(train), "fixed"), data


AF = str(Path(sys.prefix) / "bin" / "af")
"""The ``af`` command of this environment."""

# -- the miniature experiment of tests/test_experiment.py ----------------------------------------------
MINI = [
    "--train-trials", "2", "--chunk-trials", "1", "--test-trials", "1", "--seeds", "7", "--epochs", "40",
    "--observers", "0,180", "--actions", "push,bring_left", "--objects", "sphere",
]  # fmt: skip


def recorded_windows(bags: list[Path]) -> list:
    """The windows of ``bags`` with the END event of their trial, read by rosbags: (window, end) pairs."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    found = []
    with AnyReader(bags, default_typestore=store) as reader:
        ends = {}
        connections = [c for c in reader.connections if c.topic.endswith("/window") or c.topic == "/af/trial_events"]
        for connection, _, data in reader.messages(connections=connections):
            msg = reader.deserialize(data, connection.msgtype)
            if connection.topic == "/af/trial_events":
                if msg.event == END:
                    ends[msg.trial_id] = msg
            else:
                found.append(msg)
    return [(w, ends[w.trial_id]) for w in found if w.trial_id in ends]


# -- synthetic bending reaches (tests/test_baselines.py and the calibration and early-recognition tests) ---------
LAYOUT = Layout("single", ("left", "right"), ("vertical_cylinder",))


def reach(heading_deg: float, bend: float) -> np.ndarray:
    """A 5-sample reach (5, 3) towards the object at the origin from ``heading_deg``, bending sideways by
    ``bend`` metres at its middle (left for bend > 0), descending."""
    h = np.radians(heading_deg)
    along, left = np.array([np.cos(h), np.sin(h), 0.0]), np.array([-np.sin(h), np.cos(h), 0.0])
    s = np.linspace(0.0, 1.0, 5)
    return (-(0.20 - 0.16 * s))[:, None] * along + (bend * 4 * s * (1 - s))[:, None] * left + [0, 0, 0.05]


def synthetic(n: int, headings: tuple[float, float], seed: int, turn_deg: float = 0.0) -> Dataset:
    """``n`` reaches with headings uniform in ``headings`` degrees, action ``left`` bending left, ``right``
    bending right, all seen turned by ``turn_deg`` about z (an observer's egocentric view)."""
    rng = np.random.default_rng(seed)
    actions = np.array(["left", "right"])[rng.integers(0, 2, n)]
    heading = rng.uniform(*headings, n)
    hand = np.stack([reach(h, 0.03 if a == "left" else -0.03) for h, a in zip(heading, actions, strict=True)])
    hand = rotate_about_z(hand, np.full(n, np.radians(turn_deg)))
    X = hand.reshape(n, -1).astype(np.float32)
    Y = np.zeros((n, LAYOUT.n_outputs), np.float32)
    Y[:, LAYOUT.effect] = 0.1 * (hand[:, -1] - hand[:, 0])
    Y[np.arange(n), LAYOUT.action.start + (actions == "right")] = 1.0
    Y[:, LAYOUT.angle] = heading[:, None]
    split = np.full(n, "train")
    ids = np.arange(n)
    return Dataset(LAYOUT, "ef", "sim", X, Y, ids, np.zeros(n, np.int64), actions, np.full(n, "x"), split)


# -- test doubles of the experiment's stage runners (tests/test_experiment.py, test_experiment_distributed.py) ----
class InProcess:
    """A test double that tasks on the in-process cluster share with the test: Dask pickles a task's function and
    arguments even there, and this one unpickles as the very object (found again by its key)."""

    _objects: dict[int, InProcess] = {}

    def __init__(self) -> None:
        InProcess._objects[id(self)] = self

    def __reduce__(self):
        return (_in_process, (id(self),))


def _in_process(key: int) -> InProcess:
    return InProcess._objects[key]


class FakeStages(InProcess):
    """Runners for Experiment that write what a graph and the model commands would, each output unique to its
    call (a re-recorded bag differs from the first), and can be told to stop halfway like an interrupted stage."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[str] = []
        self.recordings = 0  # over every run: a bag recorded again never has the bytes of an earlier one
        self.interrupt_next = False
        self.failures: dict[str, int] = {}  # stage: how many of its next runs fail

    def _output(self, argv: list[str]) -> Path:
        return Path(argv[argv.index("--out") + 1])

    def graph(self, description, log: Path, domain: int, on_line=None) -> int:
        bag = Path(description.settings["record"])
        self.calls.append(log.parent.name)  # the stage's log directory, logs/<stage>/
        bag.mkdir(parents=True)
        (bag / "metadata.yaml").write_text(f"call: {len(self.calls)}\n")  # what a recorder writes first
        if self.interrupt_next:
            self.interrupt_next = False
            raise Interrupted("SIGINT while a graph ran")
        self.recordings += 1
        (bag / f"{bag.name}_0.mcap").write_bytes(b"trials %d" % self.recordings)  # the recorder's file name
        if self.failures.get(self.calls[-1], 0):  # the launcher's exit code when its recorder failed (a full disk)
            self.failures[self.calls[-1]] -= 1
            return 1
        return 0

    def trainer(self, argvs: list[list[str]], log: Path) -> int:
        """A study's models trained together: one ``train`` call per model, in one go."""
        return max(self.model(argv, log) for argv in argvs)

    def model(self, argv: list[str], log: Path) -> int:
        out = self._output(argv)
        self.calls.append(f"{argv[0]} {out.name}")
        if argv[0] == "train":
            out.write_bytes(b"model %d" % len(self.calls))
        else:
            out.mkdir(parents=True, exist_ok=True)
            (out / "results.json").write_text(json.dumps({"call": len(self.calls)}))
        return 0
