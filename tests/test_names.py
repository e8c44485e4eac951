"""ROS name resolution and remapping rules as the launcher computes them (af_core.names), and the graph's own
topics named relative to a node's namespace (af_core.topics.relative)."""

from __future__ import annotations

import re

import pytest

from af_core import names, topics


def test_relative_names_join_the_namespace_and_absolute_ones_stay():
    assert names.resolve("af/world_state") == "/af/world_state"
    assert names.resolve("af/world_state", "/robot1") == "/robot1/af/world_state"
    assert names.resolve("/tf", "/robot1") == "/tf"
    assert names.resolve_patterns("af/*, /tf,", "/lab/robot1") == "/lab/robot1/af/*,/tf"


def test_the_graph_topics_are_relative_and_the_standard_ones_absolute():
    assert topics.relative(topics.WORLD_STATE) == "af/world_state"
    assert topics.relative(topics.observer_topic(-90, "window")) == "af/observer_m90/window"
    for standard in topics.STANDARD_TOPICS:
        assert topics.relative(standard) == standard
    assert topics.relative("/afx/other") == "/afx/other"
    # In the root namespace the relative names are the absolute names bags, tools and tests use.
    assert names.resolve(topics.relative(topics.TRIAL_EVENTS)) == topics.TRIAL_EVENTS


@pytest.mark.parametrize(("given", "checked"), [("/", "/"), ("/robot1", "/robot1"), ("/lab/robot_1/", "/lab/robot_1")])
def test_namespaces(given, checked):
    assert names.check_namespace(given) == checked


@pytest.mark.parametrize("bad", ["robot1", "/1robot", "/robot-1", "/a//b", ""])
def test_bad_namespaces_are_refused_naming_the_form(bad):
    with pytest.raises(names.BadName, match="expected an absolute name like /robot1"):
        names.check_namespace(bad)


def test_rules_parse_like_ros_arguments():
    assert names.parse_rule("/af/world_state:=/robot/ws") == names.Rule("/af/world_state", "/robot/ws")
    rule = names.parse_rule("sim_node:af/trial_events:=events")
    assert rule == names.Rule("af/trial_events", "events", "sim_node")
    assert str(rule) == "sim_node:af/trial_events:=events"
    assert rule.applies_to("sim_node") and not rule.applies_to("af_transformer")


@pytest.mark.parametrize(
    ("bad", "says"),
    [
        ("/af/world_state", "expected [NODE:]FROM:=TO"),
        ("/af/world state:=/x", "is not a topic name"),
        ("/af/x:=", "is not a topic name"),
        ("__ns:=/robot1", "launcher's"),
        ("bad-node:/a:=/b", "expected [NODE:]FROM:=TO"),
    ],
)
def test_bad_rules_are_refused_naming_the_rule(bad, says):
    with pytest.raises(names.BadName, match=r"bad remapping rule .*" + re.escape(says)):
        names.parse_rule(bad)


def test_the_first_matching_rule_moves_a_name_in_the_node_namespace():
    rules = (
        names.parse_rule("af_transformer:af/observer_0/window:=/first"),
        names.parse_rule("/robot1/af/observer_0/window:=moved/window"),
        names.parse_rule("/tf:=tf"),
    )
    window = "af/observer_0/window"
    assert names.remap(window, "af_transformer", "/robot1", rules) == "/first"
    assert names.remap(window, "af_predictor", "/robot1", rules) == "/robot1/moved/window"
    assert names.remap(window, "af_predictor", "/", rules) == "/af/observer_0/window"  # no rule matches there
    assert names.remap("/tf", "sim_node", "/robot1", rules) == "/robot1/tf"
    assert names.ros_arguments("/robot1", rules[2:]) == ["-r", "__ns:=/robot1", "-r", "/tf:=tf"]
    assert names.ros_arguments("/", ()) == []
