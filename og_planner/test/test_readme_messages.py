"""The node messages README.md quotes are the ones the nodes send (issue 17).

Every ``ros2 param set /<node> <name> <value>`` line of the README's code blocks is applied
to the real node class (in process; the value parsed as ``ros2 param set`` parses it, with
YAML): a line commented ``# refused: <text>`` must be refused with a reason containing
``<text>``, every other line must be accepted. (Before, the comment of ``control_bound
-1.0`` quoted a message no node sends.)
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

import yaml
from rclpy.parameter import Parameter

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / 'README.md'
#: ``ros2 param set /node name value  # comment``.
PARAM_SET = re.compile(r'^ros2 param set (/\S+) (\S+) (\S+)\s*(?:#\s*(.*))?$')


def param_set_lines() -> list:
    """Return ``(node, name, value text, quoted refusal or None)`` of the README's lines."""
    lines, inside = [], False
    for line in README.read_text().splitlines():
        if line.startswith('```'):
            inside = not inside
            continue
        match = PARAM_SET.match(line.strip()) if inside else None
        if match:
            node, name, value, comment = match.groups()
            refused = None
            if comment and comment.startswith('refused:'):
                refused = comment[len('refused:'):].strip()
            lines.append((node, name, value, refused))
    return lines


@pytest.fixture(scope='module')
def nodes():
    import rclpy
    from og_planner.planner.node import PlannerNode
    from og_planner.tracker.node import TrackerNode
    from sim_robot.sim_robot_node import SimRobotNode
    context = rclpy.context.Context()
    rclpy.init(context=context)
    made = {'/planner': PlannerNode(context=context, parameter_overrides=[
                Parameter('solver_workers', value=1)]),
            '/tracker': TrackerNode(context=context),
            '/sim_robot': SimRobotNode(context=context)}
    try:
        yield made
    finally:
        for node in made.values():
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_the_readme_quotes_refusals():
    lines = param_set_lines()
    assert len(lines) >= 8, lines
    assert sum(refused is not None for *_, refused in lines) >= 3, lines


@pytest.mark.parametrize('node_name, name, text, refused', param_set_lines())
def test_quoted_messages_are_the_nodes(nodes, node_name, name, text, refused):
    node = nodes[node_name]
    before = node.get_parameter(name).value
    result = node.set_parameters([Parameter(name, value=yaml.safe_load(text))])[0]
    if refused is None:
        assert result.successful, result.reason
    else:
        assert not result.successful, f'{node_name} {name} {text}: accepted'
        assert refused in result.reason, (
            f'README quotes {refused!r}; {node_name} answers {result.reason!r}')
        assert node.get_parameter(name).value == before


def readme_inactive_message() -> str:
    """Return the README's quoted refusal of an inactive node (its lines joined)."""
    text = ' '.join(README.read_text().split())
    match = re.search(r'both with the message `([^`]+)`', text)
    assert match, 'the README quotes no inactive refusal'
    return match.group(1)


def test_quoted_inactive_refusal_is_the_nodes():
    """The planner's answer and the tracker's goal refusal while inactive, as quoted."""
    import rclpy
    from og_interfaces_msgs.srv import Plan
    from og_planner.planner.node import INACTIVE, PlannerNode
    from og_planner.tracker.node import TrackerNode
    context = rclpy.context.Context()
    rclpy.init(context=context)
    overrides = [Parameter('autostart', value=False), Parameter('solver_workers', value=1)]
    planner = PlannerNode(context=context, parameter_overrides=overrides)
    tracker = TrackerNode(context=context, parameter_overrides=overrides[:1])
    try:
        planner.trigger_configure()
        response = Plan.Response()
        planner.serve(Plan.Request(), response)
        assert response.solver_status == INACTIVE
        assert response.message == readme_inactive_message()
        tracker.trigger_configure()
        reasons = []
        tracker._reject_goal = reasons.append  # record the reason the goal is rejected with
        tracker._on_goal(None)
        assert reasons == [readme_inactive_message().replace('/planner', '/tracker')]
    finally:
        planner.trigger_shutdown()
        for node in (planner, tracker):
            node.destroy_node()
        rclpy.try_shutdown(context=context)
