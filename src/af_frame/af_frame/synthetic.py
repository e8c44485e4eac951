"""A synthetic reach-and-push hand trajectory shaped like the thesis's actions (section 4.2), for tests, the
docs and benchmarks of the frame code without the simulator."""

from __future__ import annotations

import numpy as np

from af_frame import checks

DEFAULT_START = (0.25, 0.25, 1.30)
"""A hand start position (P0) above, left of and behind an object near [0.47, 0, 1.08], metres."""


def reach_trajectory(
    obj: np.ndarray,
    heading_deg: float,
    *,
    start: np.ndarray = DEFAULT_START,
    samples: int = 20,
    circle_radius: float = 0.06,
) -> np.ndarray:
    """(samples, 3) hand positions of a reach from ``start`` through the via-points of a push.

    Via-points as in the thesis: P0 = ``start``, P1 on the horizontal circle of ``circle_radius`` metres
    around ``obj`` (3,), P2 = ``obj``, P3 opposite P1; the hand crosses the object moving along ``heading_deg``
    (degrees counter-clockwise from +x, seen from above). The path is a Catmull-Rom cubic through the via-points
    that starts and ends at rest, sampled at ``samples`` equal steps of its parameter.
    """
    obj = checks.vector3("obj", obj)
    start = checks.vector3("start", start)
    samples = checks.count("samples", samples, 2)
    heading = np.radians(float(heading_deg))
    direction = np.array([np.cos(heading), np.sin(heading), 0.0])
    via = np.stack([start, obj - circle_radius * direction, obj, obj + circle_radius * direction])
    tangents = np.zeros_like(via)
    tangents[1:-1] = (via[2:] - via[:-2]) / 2.0
    u = np.linspace(0.0, len(via) - 1, samples)
    segment = np.minimum(u.astype(int), len(via) - 2)
    t = (u - segment)[:, None]
    h00, h10, h01, h11 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t, -2 * t**3 + 3 * t**2, t**3 - t**2
    return h00 * via[segment] + h10 * tangents[segment] + h01 * via[segment + 1] + h11 * tangents[segment + 1]
