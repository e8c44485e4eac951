"""TF publishing as tf2 does it, without tf2_ros (which has no PyPI wheel): the topics, their QoS and the message.

``/tf`` carries transforms that change (reliable, volatile, keep last 100: tf2's TransformBroadcaster);
``/tf_static`` those that never do (reliable, transient local, keep last 1: tf2's StaticTransformBroadcaster,
one message holding every static transform of the publisher, so a late subscriber still gets them all).
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

TF_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""``/tf_static`` and ``/robot_description``: a late subscriber gets the last message."""


def transform_stamped(parent: str, child: str, translation, quaternion, stamp: Time) -> TransformStamped:
    """``child``'s pose in ``parent``: translation (3,) m, quaternion (4,) x, y, z, w."""
    msg = TransformStamped()
    msg.header.stamp, msg.header.frame_id, msg.child_frame_id = stamp, parent, child
    t, q = msg.transform.translation, msg.transform.rotation
    t.x, t.y, t.z = (float(v) for v in np.asarray(translation, dtype=float))
    q.x, q.y, q.z, q.w = (float(v) for v in np.asarray(quaternion, dtype=float))
    return msg
