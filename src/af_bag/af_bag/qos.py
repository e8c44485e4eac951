"""QoS profiles as rosbag2 stores them (``offered_qos_profiles``), and the profiles a recorder or replayer uses.

rosbag2 (metadata version 8, Jazzy) stores the publishers' offered profiles as a YAML string of a list of
mappings with the rmw enum values as integers; rosbags and ``ros2 bag`` parse that form.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import yaml
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

from af_core.stamps import NS_PER_S

# rmw's "infinite" durations are stored by rosbag2 as these (sec, nsec) values.
_INFINITE_SEC, _INFINITE_NSEC = 2147483647, 4294967295


def _duration(value: Duration) -> dict[str, int]:
    sec, nsec = divmod(value.nanoseconds, NS_PER_S)
    if sec >= _INFINITE_SEC or value.nanoseconds >= 0x7FFFFFFFFFFFFFFF:
        return {"sec": _INFINITE_SEC, "nsec": _INFINITE_NSEC}
    return {"sec": int(sec), "nsec": int(nsec)}


def profile_to_dict(profile: QoSProfile) -> dict[str, Any]:
    """One offered profile in rosbag2's v8 form."""
    return {
        "history": int(profile.history),
        "depth": int(profile.depth),
        "reliability": int(profile.reliability),
        "durability": int(profile.durability),
        "deadline": _duration(profile.deadline),
        "lifespan": _duration(profile.lifespan),
        "liveliness": int(profile.liveliness),
        "liveliness_lease_duration": _duration(profile.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def profiles_to_yaml(profiles: Sequence[QoSProfile]) -> str:
    """The ``offered_qos_profiles`` string of metadata.yaml and of the mcap channel metadata."""
    if not profiles:
        return ""
    return yaml.safe_dump([profile_to_dict(p) for p in profiles], sort_keys=False).strip()


def parse_profiles(text: str | list) -> list[dict[str, Any]]:
    """The stored profiles as mappings (accepts the v8 string and the v9 list form); [] when absent or bad."""
    try:
        items = yaml.safe_load(text) if isinstance(text, str) else text
    except yaml.YAMLError:
        return []
    return [item for item in items or [] if isinstance(item, dict)]


def _is(value: Any, policy: Any) -> bool:
    """Whether a stored enum value (int in v8, lower-case name in v9) is ``policy``."""
    return value == int(policy) or str(value).lower() == policy.name.lower()


def describe(profiles: Sequence[dict[str, Any]]) -> str:
    """The stored profiles in words, each distinct one once: ``reliable, transient local, keep last 1`` (and
    ``x 2`` for two publishers offering it; the depth only where it is known); ``unknown`` when none is stored."""
    words: list[str] = []
    for p in profiles:
        reliability = "reliable" if _is(p.get("reliability"), ReliabilityPolicy.RELIABLE) else "best effort"
        durability = "transient local" if _is(p.get("durability"), DurabilityPolicy.TRANSIENT_LOCAL) else "volatile"
        # DDS discovery does not carry a publisher's history depth: offered profiles say 0, which means unknown.
        depth = p.get("depth") if isinstance(p.get("depth"), int) else 0
        history = f"keep last {depth}" if depth else ""
        if _is(p.get("history"), HistoryPolicy.KEEP_ALL):
            history = "keep all"
        words.append(", ".join(w for w in (reliability, durability, history) if w))
    distinct = list(dict.fromkeys(words))
    counted = [w if words.count(w) == 1 else f"{w} x {words.count(w)}" for w in distinct]
    return "; ".join(counted) or "unknown"


def all_reliable(profiles: Sequence[dict[str, Any]]) -> bool:
    return bool(profiles) and all(_is(p.get("reliability"), ReliabilityPolicy.RELIABLE) for p in profiles)


def all_transient_local(profiles: Sequence[dict[str, Any]]) -> bool:
    return bool(profiles) and all(_is(p.get("durability"), DurabilityPolicy.TRANSIENT_LOCAL) for p in profiles)


def recording_profile(offered: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """The subscription profile that matches every publisher and loses as little as they allow.

    Like rosbag2: reliable only if every publisher is reliable (a reliable reader does not match a best-effort
    writer), transient-local only if every publisher is (so latched trial events sent before the recorder
    joined still arrive). ``depth`` is generous because the callback only hands bytes to the writer thread.
    """
    stored = [profile_to_dict(p) for p in offered]
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if all_reliable(stored) else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if all_transient_local(stored) else DurabilityPolicy.VOLATILE,
        liveliness=LivelinessPolicy.AUTOMATIC,
    )


def replay_profile(stored: Sequence[dict[str, Any]], depth: int) -> QoSProfile:
    """The publisher profile for replaying a topic: always reliable (it also serves best-effort readers), with
    the recorded durability, and a history ``depth`` the replayer never outruns (it waits for acknowledgements).
    """
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if all_transient_local(stored) else DurabilityPolicy.VOLATILE,
    )
