"""The stamp synchroniser: complete sets by stamp, within the tolerance, the stale dropped, nothing paired twice."""

import pytest

from af_core.sync import StampSynchroniser


def test_pairs_equal_stamps_in_any_arrival_order():
    sync = StampSynchroniser(("color", "depth"))
    assert sync.add("depth", 200, "d200") == 0 and sync.add("color", 100, "c100") == 0
    assert sync.pop() is None  # nothing of the same stamp yet
    sync.add("depth", 100, "d100")
    assert sync.pop() == {"color": (100, "c100"), "depth": (100, "d100")}
    sync.add("color", 200, "c200")
    assert sync.pop() == {"color": (200, "c200"), "depth": (200, "d200")}
    assert sync.pop() is None


def test_pairs_the_nearest_within_the_tolerance_and_nothing_beyond():
    sync = StampSynchroniser(("color", "depth"), tolerance_ns=10)
    sync.add("color", 1000, "c")
    sync.add("depth", 1011, "too far")
    assert sync.pop() is None
    sync.add("depth", 994, "near")
    sync.add("depth", 1004, "nearer")
    assert sync.pop() == {"color": (1000, "c"), "depth": (1004, "nearer")}
    assert StampSynchroniser(("a", "b")).tolerance_ns == 0  # exact stamps by default


def test_drops_the_stale_beyond_pending_and_never_pairs_them():
    sync = StampSynchroniser(("color", "depth"), pending=3)
    assert [sync.add("color", stamp, stamp) for stamp in (1, 2, 3, 4)] == [0, 0, 0, 1]
    sync.add("depth", 1, "d1")
    assert sync.pop() is None  # colour 1 was pushed out by three newer ones
    sync.add("depth", 2, "d2")
    assert sync.pop() == {"color": (2, 2), "depth": (2, "d2")}


def test_never_pairs_an_item_twice():
    sync = StampSynchroniser(("color", "depth"), tolerance_ns=10)
    sync.add("color", 100, "c100")
    sync.add("depth", 104, "d104")
    assert sync.pop() == {"color": (100, "c100"), "depth": (104, "d104")}
    sync.add("color", 108, "c108")  # the nearest depth image would be 104, handed out already
    sync.add("color", 100, "again")
    assert sync.pop() is None


def test_a_set_needs_every_stream_and_the_oldest_lead_goes_first():
    sync = StampSynchroniser(("color", "depth", "pose"))
    for stamp in (5, 7):
        sync.add("color", stamp, f"c{stamp}")
        sync.add("depth", stamp, f"d{stamp}")
    sync.add("pose", 7, "p7")
    assert sync.pop() == {"color": (7, "c7"), "depth": (7, "d7"), "pose": (7, "p7")}
    sync.add("pose", 5, "p5")
    assert sync.pop()["pose"] == (5, "p5")


@pytest.mark.parametrize(
    "streams, tolerance_ns, pending", [((), 0, 1), (("a", "a"), 0, 1), (("a",), -1, 1), (("a",), 0, 0)]
)
def test_refuses_bad_settings(streams, tolerance_ns, pending):
    with pytest.raises(ValueError):
        StampSynchroniser(streams, tolerance_ns, pending)
