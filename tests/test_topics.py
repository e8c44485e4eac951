import pytest

from af_core import topics


@pytest.mark.parametrize(
    ("deg", "name"),
    [
        (0, "observer_0"),
        (30, "observer_30"),
        (-90, "observer_m90"),
        (180, "observer_180"),
        (-180, "observer_180"),
        (390, "observer_30"),
        (-30, "observer_m30"),
    ],
)
def test_observer_names(deg, name):
    assert topics.observer_name(deg) == name
    assert topics.observer_name(topics.parse_observer_name(name)) == name


def test_twelve_distinct_viewpoints():
    names = {topics.observer_name(v) for v in topics.VIEWPOINTS_DEG}
    assert len(names) == 12
    assert topics.REPORT_AXIS_DEG[0] == -180 and topics.REPORT_AXIS_DEG[-1] == 180
    assert len(topics.REPORT_AXIS_DEG) == 13


def test_observer_topic():
    assert topics.observer_topic(-90, "window") == "/af/observer_m90/window"
    assert topics.observer_topic(0, "/color/image_raw") == "/af/observer_0/color/image_raw"


def test_parse_viewpoints():
    assert topics.parse_viewpoints("all") == list(topics.VIEWPOINTS_DEG)
    assert topics.parse_viewpoints("0, 30,-90,-180") == [0, 30, -90, 180]
    for bad in ("45", "x", ""):
        with pytest.raises(ValueError, match="viewpoint"):
            topics.parse_viewpoints(bad)


def test_parse_observer_name_rejects_garbage():
    with pytest.raises(ValueError, match="observer_<k>"):
        topics.parse_observer_name("camera_3")


def test_distinct_viewpoints():
    assert topics.distinct_viewpoints([0, -180, 30]) and topics.distinct_viewpoints([])
    for bad in ([45], [0, 360], [180, -180]):
        assert not topics.distinct_viewpoints(bad), bad
