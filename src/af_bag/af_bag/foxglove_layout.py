"""The Foxglove layout of the AF mirror graph (``docs/foxglove-layout.json``), built with foxglove-sdk's layouts.

Left, the 3D scene in the ``world`` frame: the robot from ``/robot_description`` moved by ``/tf``, the TF
frames (the observers' cameras among them), the Action Frame markers of the actor and one observer, and the
two observers' colour images on their image planes. Right, the two colour images, each observer's latest
prediction and the trial events.

Write it: ``python -m af_bag.foxglove_layout > docs/foxglove-layout.json`` (a test checks the file is current).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from af_core import topics

VIEWPOINTS = (0, 90)
"""The actor's head camera and the observer standing at 90 degrees."""


def layout(viewpoints: Sequence[int] = VIEWPOINTS) -> dict:
    """The layout as Foxglove's JSON (a mapping)."""
    import foxglove.layouts as fl

    scene_topics = {
        topics.observer_topic(k, "action_frame_markers"): fl.BaseRendererRosMarkerTopicSettings(visible=True)
        for k in viewpoints
    }
    scene_topics.update(
        {
            topics.observer_topic(k, "color/image_raw"): fl.BaseRendererImageTopicSettings(
                visible=True, camera_info_topic=topics.observer_topic(k, "camera_info"), distance=0.3
            )
            for k in viewpoints
        }
    )
    scene = fl.ThreeDeePanel(
        title="robot, TF, Action Frames, cameras",
        config=fl.ThreeDeeConfig(
            follow_tf="world",
            layers={
                "grid": fl.BaseRendererGridLayerSettings(layer_id="foxglove.Grid", visible=True, size=2, divisions=20),
                "robot": fl.BaseRendererUrdfLayerSettings(
                    layer_id="foxglove.Urdf",
                    instance_id="robot",
                    label="robot (/robot_description)",
                    source_type="topic",
                    topic=topics.ROBOT_DESCRIPTION,
                    visible=True,
                ),
            },
            topics=scene_topics,
        ),
    )
    images = [
        fl.SplitItem(
            content=fl.ImagePanel(
                title=f"{topics.observer_name(k)} colour",
                config=fl.ImageConfig(
                    image_mode=fl.ImageModeConfig(
                        image_topic=topics.observer_topic(k, "color/image_raw"),
                        calibration_topic=topics.observer_topic(k, "camera_info"),
                    )
                ),
            )
        )
        for k in viewpoints
    ]
    predictions = [
        fl.SplitItem(
            content=fl.RawMessagesPanel(
                title=f"{topics.observer_name(k)} prediction",
                config=fl.RawMessagesConfig(topic_path=topics.observer_topic(k, "prediction")),
            )
        )
        for k in viewpoints
    ]
    events = fl.SplitItem(
        content=fl.RawMessagesPanel(title="trial events", config=fl.RawMessagesConfig(topic_path=topics.TRIAL_EVENTS))
    )
    right = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(content=fl.SplitContainer(direction="row", items=images)),
            fl.SplitItem(content=fl.SplitContainer(direction="row", items=[*predictions, events])),
        ],
    )
    content = fl.SplitContainer(
        direction="row", items=[fl.SplitItem(proportion=3, content=scene), fl.SplitItem(proportion=2, content=right)]
    )
    return json.loads(fl.Layout(content=content).to_json())


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m af_bag.foxglove_layout",
        description="Print the AF mirror's Foxglove layout (3D scene, camera images, predictions) as JSON.",
    )
    parser.parse_args(argv)
    json.dump(layout(), sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
