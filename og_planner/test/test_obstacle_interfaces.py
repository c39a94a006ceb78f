"""Obstacles through the ROS interfaces (issue 18): messages, parameters, requests, markers.

Round trips problem -> message -> problem and problem -> parameters -> problem are exact
(float64 everywhere); bad obstacles in a request or in the parameters are refused naming
the field (``problem.obstacles[2].vertices``, ``obstacle_discs[1].radius``); the markers
draw every obstacle in the map frame with stable ids; og-plan prints them. No ROS graph
(message classes only); the planner node itself: test_planner_node.py.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip('og_interfaces_msgs.msg')
pytest.importorskip('visualization_msgs.msg')

from og_interfaces_msgs.msg import Obstacle as ObstacleMsg
from og_interfaces_msgs.msg import PlanningProblem as PlanningProblemMsg
from og_interfaces_msgs.srv import Plan
from visualization_msgs.msg import Marker

from og_planner import plan_cli
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.obstacles import ConvexPolygon, Disc, wall
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.scenarios import load_scenario
from og_planner.planner import settings as planner_settings
from og_planner.ros import conversions, markers, problem_parameters


def room() -> PlanningProblem:
    """Return the paper's first scenario with a pillar, a wall and a triangle off its path.

    Each wider than one step (``r_u = 0.8``) can jump: ``width + 2 robot_radius > 0.8``
    (the pillar and the wall 0.7 m, the triangle 0.72 m).
    """
    base = load_scenario('paper_range_squared')
    return base.copy(obstacles=[
        {'type': 'disc', 'center': [0.6, 1.4], 'radius': 0.35},
        {'type': 'wall', 'start': [-2.6, 0.0], 'end': [-2.2, 1.0], 'thickness': 0.7},
        {'type': 'polygon', 'vertices': [[1.0, -1.0], [1.8, -1.0], [1.4, -0.2]]},
    ], robot_radius=0.1, collision_probability=0.02)


def assert_same_obstacles(got, want) -> None:
    """Assert the same obstacles, bit for bit (the message and parameters carry float64)."""
    assert len(got) == len(want)
    for a, b in zip(got, want):
        assert type(a) is type(b)
        if isinstance(b, Disc):
            assert a.center.tolist() == b.center.tolist() and a.radius == b.radius
        else:
            assert a.vertices.tolist() == b.vertices.tolist()


# -- messages ------------------------------------------------------------------------------

def test_message_round_trip_is_exact():
    problem = room()
    msg = conversions.problem_to_msg(problem)
    assert [o.type for o in msg.obstacles] == [ObstacleMsg.DISC, ObstacleMsg.POLYGON,
                                               ObstacleMsg.POLYGON]
    assert len(msg.obstacles[0].vertices) == 0 and msg.obstacles[1].radius == 0.0
    assert msg.robot_radius == 0.1 and msg.collision_probability == 0.02
    full = conversions._problem_from_full_msg(msg)
    assert_same_obstacles(full.obstacles, problem.obstacles)
    assert (full.robot_radius, full.collision_probability) == (0.1, 0.02)
    # A request with every field given replaces an obstacle-free default.
    got = conversions.problem_from_msg(msg, load_scenario('paper_range_squared'))
    assert_same_obstacles(got.obstacles, problem.obstacles)
    assert (got.robot_radius, got.collision_probability) == (0.1, 0.02)
    # ... and the message of the result is the same message.
    again = conversions.problem_to_msg(got)
    assert [(o.type, o.center_x, o.center_y, o.radius, list(o.vertices))
            for o in again.obstacles] == [(o.type, o.center_x, o.center_y, o.radius,
                                           list(o.vertices)) for o in msg.obstacles]


def test_trajectory_carries_the_obstacles():
    problem = room()
    K, n = problem.horizon, problem.motion().n_x
    states = np.zeros((K + 1, n))
    traj = conversions.trajectory_to_msg(problem, states, np.tile(np.eye(n), (K + 1, 1, 1)),
                                         np.zeros((K, 2)), 'tlqg')
    got, *_ = conversions.trajectory_from_msg(traj)
    assert_same_obstacles(got.obstacles, problem.obstacles)
    assert got.robot_radius == problem.robot_radius
    assert got.collision_probability == problem.collision_probability


def test_empty_request_fields_take_the_node_defaults():
    defaults = room()
    got = conversions.problem_from_msg(PlanningProblemMsg(), defaults)
    assert_same_obstacles(got.obstacles, defaults.obstacles)
    assert (got.robot_radius, got.collision_probability) == (0.1, 0.02)
    # An obstacle-free node: a request's 0 delta is the default 0.05, its 0 radius a point.
    plain = conversions.problem_from_msg(PlanningProblemMsg(),
                                         load_scenario('paper_range_squared'))
    assert plain.obstacles == () and plain.robot_radius == 0.0
    assert plain.collision_probability == 0.05
    # Given fields replace the defaults' one by one.
    msg = PlanningProblemMsg(obstacles=[ObstacleMsg(type=ObstacleMsg.DISC, center_x=1.0,
                                                    center_y=-1.0, radius=0.4)],
                             collision_probability=0.1)
    got = conversions.problem_from_msg(msg, defaults)
    assert_same_obstacles(got.obstacles, (Disc([1.0, -1.0], 0.4),))
    assert (got.robot_radius, got.collision_probability) == (0.1, 0.1)


def _bad(index_fields):
    msgs = [ObstacleMsg(type=ObstacleMsg.DISC, center_x=1.0, center_y=-1.0, radius=0.2)] * 2
    return msgs + [index_fields]


@pytest.mark.parametrize('obstacle, field', [
    (ObstacleMsg(type=7), 'problem.obstacles[2].type'),
    (ObstacleMsg(type=ObstacleMsg.DISC, center_x=1.0, radius=-0.2), 'problem.obstacles[2].radius'),
    (ObstacleMsg(type=ObstacleMsg.DISC, center_x=float('nan'), radius=0.2),
     'problem.obstacles[2].center'),
    (ObstacleMsg(type=ObstacleMsg.DISC, center_x=3.0, radius=0.2, vertices=[0.0, 1.0]),
     'problem.obstacles[2].vertices'),
    (ObstacleMsg(type=ObstacleMsg.POLYGON, vertices=[0.0, 3.0, 1.0, 3.0, 1.0]),
     'problem.obstacles[2].vertices'),
    (ObstacleMsg(type=ObstacleMsg.POLYGON, vertices=[0.0, 3.0, 1.0, 3.0, 2.0, 3.0]),
     'problem.obstacles[2].vertices'),  # collinear
    (ObstacleMsg(type=ObstacleMsg.POLYGON, vertices=[0., 3., 2., 3., 1., 3.5, 2., 4., 0., 4.]),
     'problem.obstacles[2].vertices'),  # not convex
    (ObstacleMsg(type=ObstacleMsg.POLYGON, radius=0.5, vertices=[0., 3., 1., 3., 1., 4.]),
     'problem.obstacles[2].radius'),
])
def test_bad_obstacles_in_a_request_are_refused_naming_the_field(obstacle, field):
    msg = PlanningProblemMsg(obstacles=_bad(obstacle))
    with pytest.raises(ProblemError) as info:
        conversions.problem_from_msg(msg, load_scenario('paper_range_squared'))
    assert str(info.value).startswith(field), str(info.value)
    assert info.value.field.startswith(field)


@pytest.mark.parametrize('change, field', [
    ({'robot_radius': -0.1}, 'problem.robot_radius'),
    ({'collision_probability': 0.7}, 'problem.collision_probability'),
    # The start (-1.5, -0.5) inside a disc.
    ({'obstacles': [ObstacleMsg(type=ObstacleMsg.DISC, center_x=-1.5, center_y=-0.4,
                                radius=0.3)]}, 'problem.start_mean'),
    # The goal (-1, 2.25) within robot_radius of a disc.
    ({'obstacles': [ObstacleMsg(type=ObstacleMsg.DISC, center_x=-1.0, center_y=2.6,
                                radius=0.3)], 'robot_radius': 0.1}, 'problem.goal'),
])
def test_bad_obstacle_fields_are_refused_naming_the_field(change, field):
    with pytest.raises(ProblemError, match=f'^{field.replace(".", r"[.]")}'):
        conversions.problem_from_msg(PlanningProblemMsg(**change),
                                     load_scenario('paper_range_squared'))


def test_request_caps_refuse_too_many_obstacles_before_reading_them():
    settings = planner_settings.settings_from_parameters(
        problem_parameters.problem_to_parameters(load_scenario('paper_range_squared')))
    request = Plan.Request()
    request.problem.obstacles = [ObstacleMsg()] * 501
    with pytest.raises(ProblemError, match=r'^problem\.obstacles: 501 obstacles'):
        planner_settings.check_request_sizes(request, settings)
    request.problem.obstacles = [ObstacleMsg(type=ObstacleMsg.POLYGON, vertices=[0.0] * 130)]
    with pytest.raises(ProblemError, match=r'^problem\.obstacles\[0\]\.vertices: 130 values'):
        planner_settings.check_request_sizes(request, settings)


def test_a_request_job_carries_the_obstacles():
    settings = planner_settings.settings_from_parameters(
        problem_parameters.problem_to_parameters(room()))
    job = planner_settings.job_from_request(Plan.Request(), settings)
    assert_same_obstacles(job.problem.obstacles, room().obstacles)
    assert job.problem.robot_radius == 0.1


def test_a_request_whose_step_can_jump_a_wall_is_refused_naming_control_bound():
    # The node's request path (job_from_request): one step of r_u = 0.8 can jump a wall of
    # 0.1 + 2 r = 0.3 m, so the request is refused naming control_bound; the node's
    # defaults are unchanged and the same request with a wall thick enough is planned.
    settings = planner_settings.settings_from_parameters(
        problem_parameters.problem_to_parameters(load_scenario('paper_range_squared')))
    request = Plan.Request()
    request.problem.obstacles = conversions.obstacles_to_msg(
        [wall([-3.3, -1.0], [-3.3, 2.5], 0.1)])
    request.problem.robot_radius = 0.1
    with pytest.raises(ProblemError, match=r'^problem\.control_bound = 0\.8: one step can move '
                                           r'0\.8 m, which can jump over obstacles\[0\]') as info:
        planner_settings.job_from_request(request, settings)
    assert info.value.field == 'problem.control_bound'
    assert settings.problem.obstacles == () and settings.problem.control_bound == 0.8
    request.problem.obstacles = conversions.obstacles_to_msg(
        [wall([-3.3, -1.0], [-3.3, 2.5], 0.7)])
    job = planner_settings.job_from_request(request, settings)
    assert_same_obstacles(job.problem.obstacles, (wall([-3.3, -1.0], [-3.3, 2.5], 0.7),))
    assert job.problem.control_bound == 0.8

# -- parameters ----------------------------------------------------------------------------

def test_parameter_round_trip_is_exact_and_walls_become_polygons():
    problem = room()
    values = problem_parameters.problem_to_parameters(problem)
    assert values['obstacle_discs'] == [0.6, 1.4, 0.35]
    assert values['obstacle_walls'] == []  # the wall is stored as its polygon
    assert values['obstacle_polygon_sizes'] == [4, 3]
    assert (values['robot_radius'], values['collision_probability']) == (0.1, 0.02)
    got = problem_parameters.problem_from_parameters(values)
    assert_same_obstacles(got.obstacles, problem.obstacles)
    assert (got.robot_radius, got.collision_probability) == (0.1, 0.02)
    # Walls: the model's wall(start, end, thickness); order discs, walls, polygons.
    values.update(obstacle_walls=[-2.6, 0.0, -2.2, 1.0, 0.7], obstacle_polygon_sizes=[3],
                  obstacle_polygon_vertices=[1.0, -1.0, 1.8, -1.0, 1.4, -0.2])
    got = problem_parameters.problem_from_parameters(values)
    assert_same_obstacles(got.obstacles, problem.obstacles)
    assert_same_obstacles(got.obstacles[1:2], (wall([-2.6, 0.0], [-2.2, 1.0], 0.7),))
    # An obstacle-free problem's parameters: empty lists, r = 0, delta = 0.05.
    plain = problem_parameters.problem_to_parameters(load_scenario('paper_range_squared'))
    assert [plain[k] for k in problem_parameters.OBSTACLE_PARAMETERS] == [[], [], [], [],
                                                                           0.0, 0.05]


@pytest.mark.parametrize('change, field', [
    ({'obstacle_discs': [1.0, 1.0]}, 'obstacle_discs'),
    ({'obstacle_discs': [1.0, -1.0, 0.2, 1.0, 1.0, -0.2]}, 'obstacle_discs[1].radius'),
    ({'obstacle_walls': [0.0, 3.0, 0.0, 3.0, 0.1]}, 'obstacle_walls[0].end'),
    ({'obstacle_walls': [0.0, 3.0, 1.0, 3.0, 0.0]}, 'obstacle_walls[0].thickness'),
    ({'obstacle_polygon_sizes': [3], 'obstacle_polygon_vertices': [0.0, 3.0, 1.0, 3.0]},
     'obstacle_polygon_sizes'),
    ({'obstacle_polygon_sizes': [2], 'obstacle_polygon_vertices': [0.0, 3.0, 1.0, 3.0]},
     'obstacle_polygon_sizes'),
    ({'obstacle_polygon_sizes': [3],
      'obstacle_polygon_vertices': [0.0, 3.0, 1.0, 3.0, 2.0, 3.0]},
     'obstacle_polygon_vertices[0].vertices'),
    ({'obstacle_polygon_sizes': [3.0]}, 'obstacle_polygon_sizes'),
    ({'robot_radius': -1.0}, 'robot_radius'),
    ({'collision_probability': 0.0}, 'collision_probability'),
    ({'obstacle_discs': [-1.5, -0.5, 0.1]}, 'start_mean'),
])
def test_bad_obstacle_parameters_are_refused_naming_the_parameter(change, field):
    values = problem_parameters.problem_to_parameters(load_scenario('paper_range_squared'))
    with pytest.raises(ProblemError) as info:
        problem_parameters.problem_from_parameters({**values, **change})
    assert str(info.value).startswith(field), str(info.value)


def test_planner_declares_the_obstacle_parameters():
    specs = {s.name: s for s in planner_settings.parameter_specs(room())}
    assert set(problem_parameters.OBSTACLE_PARAMETERS) <= set(specs)
    assert specs['obstacle_discs'].default == [0.6, 1.4, 0.35]
    assert specs['collision_probability'].range == (0.0, 0.5)
    assert specs['robot_radius'].default == 0.1


# -- markers -------------------------------------------------------------------------------

def _plan_markers(problem, frame_id='map'):
    K, n = problem.horizon, problem.motion().n_x
    states = np.linspace(problem.start_mean, np.r_[problem.goal], K + 1)
    covs = np.tile(0.01 * np.eye(n), (K + 1, 1, 1))
    return markers.plan_markers(states, covs, problem.landmarks, problem.landmark_ids,
                                problem.goal, problem.goal_radius, frame_id,
                                obstacles=problem.obstacles, robot_radius=problem.robot_radius)


def test_obstacle_markers_types_ids_and_frame():
    problem = room()
    out = _plan_markers(problem, frame_id='world')
    by_ns = {}
    for m in out.markers[1:]:
        by_ns.setdefault(m.ns, []).append(m)
        assert m.header.frame_id == 'world'
    fills = by_ns[markers.NS_OBSTACLES]
    assert [m.id for m in fills] == [0, 1, 2]
    assert [m.type for m in fills] == [Marker.CYLINDER, Marker.TRIANGLE_LIST,
                                       Marker.TRIANGLE_LIST]
    disc = fills[0]
    assert (disc.pose.position.x, disc.pose.position.y) == (0.6, 1.4)
    assert disc.scale.x == disc.scale.y == 0.7
    # A polygon of V corners: a fan of V - 2 triangles from its first corner, unit scale.
    assert len(fills[1].points) == 3 * 2 and len(fills[2].points) == 3
    assert (fills[2].scale.x, fills[2].scale.y, fills[2].scale.z) == (1.0, 1.0, 1.0)
    corners = problem.obstacles[2].vertices
    assert [(p.x, p.y) for p in fills[2].points] == [tuple(c) for c in corners]
    outlines = by_ns[markers.NS_OBSTACLE_OUTLINES]
    assert [m.id for m in outlines] == [0, 1, 2]
    assert all(m.type == Marker.LINE_STRIP for m in outlines)
    # Closed: the strip ends where it starts; the polygon's through its corners.
    for m in outlines:
        assert (m.points[0].x, m.points[0].y) == pytest.approx((m.points[-1].x, m.points[-1].y))
    assert len(outlines[1].points) == 5
    # The disc's outline is its circle.
    xy = np.array([(p.x, p.y) for p in outlines[0].points])
    np.testing.assert_allclose(np.hypot(*(xy - [0.6, 1.4]).T), 0.35, atol=1e-12)
    # Inflated by r = 0.1: every point at distance r from the obstacle.
    inflated = by_ns[markers.NS_OBSTACLE_INFLATED]
    assert [m.id for m in inflated] == [0, 1, 2]
    for m, obstacle in zip(inflated, problem.obstacles):
        xy = np.array([(p.x, p.y) for p in m.points])
        np.testing.assert_allclose(obstacle.signed_distance(xy), 0.1, atol=1e-12)
    # The same problem: the same markers (stable ids, same geometry).
    again = _plan_markers(problem, frame_id='world')
    assert [(m.ns, m.id, m.type, len(m.points)) for m in again.markers] == \
        [(m.ns, m.id, m.type, len(m.points)) for m in out.markers]


def test_obstacle_free_markers_are_unchanged():
    problem = load_scenario('paper_range_squared')
    out = _plan_markers(problem)
    assert not {m.ns for m in out.markers} & set(markers.OBSTACLE_NAMESPACES)
    # A point robot: no inflated outlines.
    out = _plan_markers(room().copy(robot_radius=0.0))
    assert markers.NS_OBSTACLE_INFLATED not in {m.ns for m in out.markers}
    assert markers.NS_OBSTACLES in {m.ns for m in out.markers}


# -- og-plan -------------------------------------------------------------------------------

def test_og_plan_prints_and_returns_the_obstacles(tmp_path, capsys):
    import yaml
    path = tmp_path / 'room.yaml'
    problem = room()
    path.write_text(yaml.safe_dump(problem.to_dict()))
    plan_cli.main([str(path), '--max-iterations', '3', '--json'])
    doc = json.loads(capsys.readouterr().out)
    assert doc['definition']['obstacles'] == [o.to_dict() for o in problem.obstacles]
    assert doc['definition']['robot_radius'] == 0.1
    assert all('min_clearance' in row for row in doc['results'])
    initial = doc['results'][0]
    expected = problem.obstacle_map().clearance(np.array(initial['states'])[1:, :2]).min()
    assert initial['min_clearance'] == pytest.approx(expected, abs=1e-12)
    plan_cli.main([str(path), '--max-iterations', '3'])
    text = capsys.readouterr().out
    assert 'obstacles: 3 (robot radius 0.1 m, collision probability 0.02 per step)' in text
    assert '[0] disc centre (0.6, 1.4) radius 0.35' in text
    assert 'min clearance of the planned means' in text


def test_og_plan_json_of_an_obstacle_free_problem_has_no_obstacle_keys(capsys):
    plan_cli.main(['paper_range_squared', '--max-iterations', '3', '--json'])
    doc = json.loads(capsys.readouterr().out)
    assert 'obstacles' not in doc['definition']
    assert not any('min_clearance' in row for row in doc['results'])


def test_polygons_round_trip_in_their_stored_orientation():
    clockwise = ConvexPolygon([[0.0, 3.0], [0.0, 4.0], [1.0, 4.0], [1.0, 3.0]])
    msg = conversions.obstacles_to_msg([clockwise])
    got = conversions.obstacles_from_msg(msg)
    assert got[0].vertices.tolist() == clockwise.vertices.tolist()


def test_a_recorded_plan_decoded_by_rosbags_gives_the_obstacles():
    serialization = pytest.importorskip('rclpy.serialization')
    from og_planner.bag.interfaces import project_typestore
    problem = room()
    K, n = problem.horizon, problem.motion().n_x
    traj = conversions.trajectory_to_msg(problem, np.zeros((K + 1, n)),
                                         np.tile(np.eye(n), (K + 1, 1, 1)), np.zeros((K, 2)),
                                         'tlqg')
    decoded = project_typestore().deserialize_cdr(serialization.serialize_message(traj),
                                                  'og_interfaces_msgs/msg/BeliefTrajectory')
    got, *_ = conversions.trajectory_from_msg(decoded)
    assert_same_obstacles(got.obstacles, problem.obstacles)
    assert (got.robot_radius, got.collision_probability) == (0.1, 0.02)
    # Discs (an empty float64[] vertices) anywhere in the list, at any offset.
    store = project_typestore()
    disc, polygon = problem.obstacles[0], problem.obstacles[2]
    for obstacles in ([disc, disc], [polygon, disc], [disc, polygon, disc], [disc]):
        msg = conversions.problem_to_msg(problem.copy(obstacles=obstacles))
        decoded = store.deserialize_cdr(serialization.serialize_message(msg),
                                        'og_interfaces_msgs/msg/PlanningProblem')
        assert_same_obstacles(conversions._problem_from_full_msg(decoded).obstacles, obstacles)
    for obstacle in conversions.obstacles_to_msg([disc, polygon]):
        data = serialization.serialize_message(obstacle)
        assert store.deserialize_cdr(data, 'og_interfaces_msgs/msg/Obstacle').type == obstacle.type


def test_the_memory_budget_counts_the_obstacles():
    settings = planner_settings.settings_from_parameters(
        problem_parameters.problem_to_parameters(load_scenario('paper_range_squared')))
    request = Plan.Request(objective='tlqg')
    request.problem.horizon = 3000  # stage-wise T-LQG without obstacles: O(K), accepted
    job = planner_settings.job_from_request(request, settings)
    assert job.problem.horizon == 3000
    request.problem.obstacles = conversions.obstacles_to_msg(room().obstacles[:2])
    request.problem.robot_radius = room().robot_radius  # (a point could jump them)
    with pytest.raises(ProblemError, match=r'problem\.obstacles = 2 obstacles: a tlqg solve '
                                           r'needs an estimated .* max_request_bytes'):
        planner_settings.job_from_request(request, settings)
