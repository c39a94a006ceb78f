"""Tests of the planner node, its parameter file, its RViz messages and the launch file.

* Pure tests: the YAML equals the core's scenario, the covariance-ellipse geometry (against
  closed forms and filterpy), the markers, the launch file (parsed; built if ``launch`` is
  installed).
* In-process ROS tests: one :class:`PlannerNode` and a client node in an rclpy context on
  a leased ``ROS_DOMAIN_ID``, spun by a multi-threaded executor in a background thread;
  every wait is bounded.
* One cross-process test: the installed ``planner_node`` with the installed parameter
  file, stopped by SIGINT (exit code 0), and refused start-up parameters (exit code 1).
"""
from __future__ import annotations

import ast
import dataclasses
import importlib.util
import math
import signal
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('og_interfaces_msgs.srv')
pytest.importorskip('visualization_msgs.msg')

from rclpy.executors import MultiThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from rcl_interfaces.srv import SetParameters  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402
from nav_msgs.msg import Path as PathMsg  # noqa: E402

from og_interfaces_msgs.msg import BeliefTrajectory  # noqa: E402
from og_interfaces_msgs.srv import Plan  # noqa: E402

from og_planner.ros import conversions, markers  # noqa: E402
from og_planner.planner import node as planner_node  # noqa: E402
from og_planner.core.planning import optimizer  # noqa: E402
from og_planner.core.models.scenarios import load_scenario  # noqa: E402
from og_planner.ros.processes import (  # noqa: E402
    ExecutableNotFoundError,
    allocate_domain_id,
    find_executable,
    start_node,
    wait_until,
)
from og_planner.ros import problem_parameters  # noqa: E402
from og_planner.planner import settings as planner_settings  # noqa: E402
from og_planner.core.models import geometry  # noqa: E402
from og_planner.core.planning import plan_result  # noqa: E402
from og_planner.core.models import errors  # noqa: E402

PKG = Path(__file__).resolve().parents[1]
CONFIG = PKG / 'config' / 'paper_range_squared.yaml'
LAUNCH = PKG / 'launch' / 'demo.launch.py'
TIMEOUT = 10.0


def _covariances(traj: BeliefTrajectory) -> np.ndarray:
    n = traj.state_dim
    return np.array([np.reshape(b.covariance, (n, n)) for b in traj.beliefs])


def _means(traj: BeliefTrajectory) -> np.ndarray:
    return np.array([list(b.mean) for b in traj.beliefs])


# -- the parameter file -------------------------------------------------------------------

def test_yaml_equals_core_scenario():
    data = yaml.safe_load(CONFIG.read_text())
    shared = data['/**']['ros__parameters']
    expected = problem_parameters.problem_to_parameters(load_scenario('paper_range_squared'))
    # An empty list is left out of the file (its default): rcl cannot type a [] from YAML.
    unset = {name for name, value in expected.items() if value == []}
    assert unset <= {'landmark_covariances', 'obstacle_discs', 'obstacle_walls',
                     'obstacle_polygon_sizes', 'obstacle_polygon_vertices'}
    expected = {name: value for name, value in expected.items() if name not in unset}
    assert set(shared) == set(expected)
    for name, value in expected.items():
        if isinstance(value, list) and value and isinstance(value[0], float):
            assert all(isinstance(v, float) for v in shared[name]), name  # typed as doubles
            np.testing.assert_allclose(shared[name], value, rtol=0, atol=1e-12, err_msg=name)
        elif isinstance(value, float):
            assert isinstance(shared[name], float), name
            assert shared[name] == pytest.approx(value, abs=1e-12), name
        else:
            assert shared[name] == value, name
    planner = data['/**/planner']['ros__parameters']  # any namespace
    assert planner == {k: v[0] for k, v in planner_settings.PLANNER_PARAMETERS.items()}
    # Every parameter the node declares is in the file, with its declared type.
    assert set(shared) | set(planner) | unset == set(planner_settings.PARAMETER_TYPES)
    for name, value in {**shared, **planner}.items():
        assert Parameter(name, value=value).type_ == planner_settings.PARAMETER_TYPES[name], name


def test_parameters_round_trip_and_refusals():
    scenario = load_scenario('paper_range_squared')
    values = {**problem_parameters.problem_to_parameters(scenario),
              **{k: v[0] for k, v in planner_settings.PLANNER_PARAMETERS.items()}}
    settings = planner_settings.settings_from_parameters(values)
    np.testing.assert_array_equal(settings.problem.initial_controls, scenario.initial_controls)
    np.testing.assert_array_equal(settings.problem.landmarks, scenario.landmarks)
    for change, field in [({'horizon': 0}, 'horizon'), ({'control_bound': -1.0}, 'control_bound'),
                          ({'initial_covariance': [1.0, 2.0, 3.0]}, 'initial_covariance'),
                          ({'landmark_ids': [0, 1]}, 'landmark_ids'),
                          ({'distance_noise_coeff': -0.5}, 'distance_noise_coeff'),
                          ({'initial_path': [0.1] * 4}, 'initial_path'),
                          ({'default_objective': 'foo'}, 'default_objective'),
                          ({'time_limit': -1.0}, 'time_limit')]:
        with pytest.raises(errors.ProblemError, match=field):
            planner_settings.settings_from_parameters({**values, **change})


# -- ellipse geometry and markers ----------------------------------------------------------

def test_covariance_ellipse_closed_forms():
    assert geometry.covariance_ellipse(np.diag([4.0, 1.0])) == (2.0, 1.0, 0.0)
    a, b, yaw = geometry.covariance_ellipse(np.diag([1.0, 9.0]), n_sigma=2.0)
    assert (a, b) == pytest.approx((6.0, 2.0)) and yaw == pytest.approx(math.pi / 2)
    for angle in (0.3, -1.2, 1.5, 2.8):
        R = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
        P = R @ np.diag([0.09, 0.01]) @ R.T
        a, b, yaw = geometry.covariance_ellipse(P)
        assert (a, b) == pytest.approx((0.3, 0.1), rel=1e-12)
        # The axis angle is defined modulo pi.
        assert math.sin(yaw - angle) == pytest.approx(0.0, abs=1e-12)
        assert -math.pi / 2 < yaw <= math.pi / 2
    # Singular (rank 1) and round-off-negative covariances give a zero minor axis.
    a, b, yaw = geometry.covariance_ellipse(np.array([[1.0, 1.0], [1.0, 1.0]]))
    assert (a, b, yaw) == pytest.approx((math.sqrt(2.0), 0.0, math.pi / 4))
    with pytest.raises(ValueError, match='covariance'):
        geometry.covariance_ellipse(np.eye(3))
    with pytest.raises(ValueError, match='covariance'):
        geometry.covariance_ellipse([[np.nan, 0.0], [0.0, 1.0]])


def test_covariance_ellipse_matches_filterpy():
    stats = pytest.importorskip('filterpy.stats')
    rng = np.random.default_rng(3)
    for _ in range(20):
        A = rng.normal(size=(2, 2))
        P = A @ A.T + 1e-3 * np.eye(2)
        angle, width, height = stats.covariance_ellipse(P, deviations=1)
        a, b, yaw = geometry.covariance_ellipse(P)
        assert (a, b) == pytest.approx((width, height), rel=1e-10)
        assert math.sin(yaw - angle) == pytest.approx(0.0, abs=1e-10)


def test_plan_markers_and_path():
    problem = load_scenario('paper_range_squared')
    result = plan_result.evaluate(problem, problem.initial_guess())
    P = result.evolution.P_post
    array = markers.plan_markers(result.states, P, problem.landmarks, problem.landmark_ids,
                                 problem.goal, problem.goal_radius, 'map')
    assert array.markers[0].action == Marker.DELETEALL
    by_ns = {}
    for m in array.markers[1:]:
        assert m.action == Marker.ADD and m.header.frame_id == 'map'
        by_ns.setdefault(m.ns, []).append(m)
    assert set(by_ns) == set(markers.NAMESPACES) - {markers.NS_HEADING}  # no heading
    L, K = len(problem.landmark_ids), problem.horizon
    assert [m.id for m in by_ns['landmarks']] == [0, 1, 2]
    assert len(by_ns['landmark_discs']) == len(by_ns['landmark_labels']) == L
    lm = by_ns['landmarks'][2]
    assert (lm.pose.position.x, lm.pose.position.y) == (2.0, 1.0) and lm.type == Marker.SPHERE
    (goal,) = by_ns['goal']
    assert goal.type == Marker.CYLINDER and goal.scale.x == goal.scale.y == pytest.approx(0.2)
    assert (goal.pose.position.x, goal.pose.position.y) == (-1.0, 2.25)
    (line,) = by_ns['path']
    assert line.type == Marker.LINE_STRIP and len(line.points) == K + 1
    ellipses = by_ns['covariance']
    assert [m.id for m in ellipses] == list(range(K + 1))
    for t, m in enumerate(ellipses):
        lam = np.linalg.eigvalsh(P[t, :2, :2])
        assert (m.scale.x, m.scale.y) == pytest.approx((2 * math.sqrt(lam[1]),
                                                        2 * math.sqrt(lam[0])), rel=1e-12)
        assert (m.pose.position.x, m.pose.position.y) == tuple(result.states[t, :2])
        yaw = 2 * math.atan2(m.pose.orientation.z, m.pose.orientation.w)
        major = np.array([math.cos(yaw), math.sin(yaw)])
        assert major @ P[t, :2, :2] @ major == pytest.approx(lam[1], rel=1e-9)
    path = markers.plan_path(result.states, 'map')
    assert len(path.poses) == K + 1 and path.header.frame_id == 'map'
    assert path.poses[-1].pose.position.x == result.states[-1, 0]
    assert path.poses[0].pose.orientation.w == 1.0
    # Unicycle states (x, y, theta): the pose carries the heading.
    uni = markers.plan_path(np.array([[0.0, 0.0, math.pi / 2]]))
    assert uni.poses[0].pose.orientation.z == pytest.approx(math.sqrt(0.5))


# -- the launch file -----------------------------------------------------------------------

def test_launch_file_names_the_three_nodes():
    tree = ast.parse(LAUNCH.read_text(), filename=str(LAUNCH))
    nodes, arguments, shares, conditional = [], {}, [], []
    for call in (n for n in ast.walk(tree) if isinstance(n, ast.Call)):
        name = getattr(call.func, 'id', getattr(call.func, 'attr', ''))
        keywords = {k.arg: k.value for k in call.keywords}
        if name == 'Node':
            nodes.append((ast.literal_eval(keywords['package']),
                          ast.literal_eval(keywords['executable'])))
            assert isinstance(keywords['parameters'], ast.List)
            if 'condition' in keywords:
                conditional.append((nodes[-1][1], ast.unparse(keywords['condition'])))
        elif name == 'DeclareLaunchArgument':
            arguments[ast.literal_eval(call.args[0])] = keywords.get('default_value')
        elif name == 'FindPackageShare':
            shares.append(ast.literal_eval(call.args[0]))
    assert sorted(nodes) == [('og_planner', 'planner_node'), ('og_planner', 'recorder_node'),
                             ('og_planner', 'tracker_node'), ('sim_robot', 'sim_robot_node')]
    assert {'params_file', 'sim_mode', 'namespace', 'record', 'output'} <= set(arguments)
    # The recorder is optional (record:=true), off by default.
    assert conditional == [('recorder_node', 'IfCondition(record)')]
    assert ast.literal_eval(arguments['record']) == 'false'
    assert "record = LaunchConfiguration('record')" in LAUNCH.read_text()
    assert set(shares) == {'og_planner'} and 'paper_range_squared.yaml' in LAUNCH.read_text()


def test_launch_file_builds():
    if not all(importlib.util.find_spec(m) for m in ('launch', 'launch_ros')):
        pytest.skip('launch / launch_ros not installed (not on any registry here)')
    spec = importlib.util.spec_from_file_location('demo_launch', LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    from launch import LaunchDescription
    from launch_ros.actions import Node
    assert isinstance(description, LaunchDescription)
    assert len([e for e in description.entities if isinstance(e, Node)]) == 4


# -- the node, in process ------------------------------------------------------------------

class Graph:
    """The planner node, a client node and a background multi-threaded executor."""

    def __init__(self, context) -> None:
        self.node = planner_node.PlannerNode(context=context)
        self.client = rclpy.create_node('planner_test_client', context=context)
        self.plan_client = self.client.create_client(Plan, 'plan')
        self.received = {'trajectory': [], 'path': [], 'markers': []}
        for key, msg_type, topic in (
                ('trajectory', BeliefTrajectory, planner_node.TRAJECTORY_TOPIC),
                ('path', PathMsg, planner_node.PATH_TOPIC),
                ('markers', MarkerArray, planner_node.MARKERS_TOPIC)):
            self.client.create_subscription(msg_type, topic, self.received[key].append,
                                            planner_node.LATCHED_QOS)
        self.executor = MultiThreadedExecutor(num_threads=4, context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.client)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        assert self.plan_client.wait_for_service(timeout_sec=TIMEOUT)

    def call(self, client, request, timeout: float = TIMEOUT):
        future = client.call_async(request)
        wait_until(future.done, timeout, what=f'response of {client.srv_name}')
        return future.result()

    def plan(self, **fields) -> Plan.Response:
        return self.call(self.plan_client, Plan.Request(**fields))

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=TIMEOUT)
        self.thread.join(timeout=TIMEOUT)
        self.client.destroy_node()
        self.node.destroy_node()


@pytest.fixture(scope='module')
def graph():
    with allocate_domain_id() as lease:
        context = rclpy.context.Context()
        rclpy.init(context=context, domain_id=lease.domain_id)
        g = None
        try:
            g = Graph(context)
            yield g
        finally:
            if g is not None:
                g.close()
            rclpy.try_shutdown(context=context)


def test_empty_request_plans_the_default_problem(graph):
    response = graph.plan()
    assert response.success, response.message
    assert response.solver_status == 'converged'
    traj = response.trajectory
    assert traj.objective == 'tlqg' and traj.og_measure == ''
    assert traj.header.frame_id == 'map' and traj.beliefs[3].header.frame_id == 'map'
    assert (traj.state_dim, traj.control_dim, len(traj.beliefs)) == (2, 2, 8)
    scenario = load_scenario('paper_range_squared')
    assert traj.problem == conversions.problem_to_msg(scenario)
    # The same numbers as the core for the same problem.
    expected = optimizer.plan(scenario, optimizer.PlanSettings('tlqg'))
    np.testing.assert_allclose(_covariances(traj), expected.evolution.P_post, rtol=0, atol=1e-9)
    np.testing.assert_allclose(_means(traj), expected.states, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.reshape(traj.controls, (7, 2)), expected.controls, atol=1e-9)
    assert response.sum_trace_covariance == pytest.approx(expected.sum_trace, abs=1e-9)
    assert response.objective_value == pytest.approx(expected.objective_value, abs=1e-9)
    assert response.iterations == expected.iterations and response.solve_time > 0


def test_request_fields_override_the_defaults(graph):
    request = Plan.Request(objective='tlqg')
    request.problem.goal_radius = 0.2
    request.problem.measurement_noise = 0.05
    response = graph.call(graph.plan_client, request)
    assert response.success, response.message
    assert response.trajectory.problem.goal_radius == 0.2
    expected = optimizer.plan(load_scenario('paper_range_squared').copy(
        goal_radius=0.2, measurement_noise=0.05), optimizer.PlanSettings('tlqg'))
    np.testing.assert_allclose(_covariances(response.trajectory), expected.evolution.P_post,
                               rtol=0, atol=1e-9)


def test_plans_carry_an_identity_and_replans_keep_it(graph):
    first, second = graph.plan(), graph.plan()
    ids = [r.trajectory.plan_id for r in (first, second)]
    assert all(ids) and ids[0] != ids[1]  # a fresh id for every new plan
    assert (first.trajectory.revision, first.trajectory.start_step) == (0, 0)
    replan = graph.plan(plan_id=ids[0], revision=3, start_step=2)
    assert replan.success, replan.message
    assert conversions.trajectory_identity(replan.trajectory) == (ids[0], 3, 2)
    latest = wait_until(lambda: graph.received['trajectory']
                        and graph.received['trajectory'][-1].revision == 3 or None,
                        TIMEOUT, what='the published replan')
    assert latest
    for fields, named in (({'plan_id': 'x' * 65}, 'plan_id'), ({'plan_id': 'a b'}, 'plan_id'),
                          ({'revision': 1}, 'revision'), ({'start_step': 4}, 'start_step')):
        response = graph.plan(**fields)
        assert response.solver_status == planner_node.INVALID_REQUEST, fields
        assert named in response.message, response.message


@pytest.mark.parametrize('objective, measure', [('og', ''), ('sfim', 'det_inv')])
def test_og_and_sfim(graph, objective, measure):
    response = graph.plan(objective=objective, og_measure=measure)
    assert response.success, response.message
    traj = response.trajectory
    assert traj.objective == objective
    assert traj.og_measure == (measure or 'condition_number')
    expected = optimizer.plan(load_scenario('paper_range_squared'),
                              optimizer.PlanSettings(objective, measure or 'condition_number'))
    np.testing.assert_allclose(_covariances(traj), expected.evolution.P_post, rtol=0, atol=1e-9)


def test_lin_aware_publishes_its_promised_covariances(graph):
    """Issue 11: a lin_aware plan carries its promise and the filter it assumes.

    The covariances it promises (``planned_P``, not the nominal Riccati), their sum, and
    the filter they assume; the markers draw them.
    """
    scenario = load_scenario('paper_range_squared')
    published = len(graph.received['markers'])
    response = graph.plan(objective='lin_aware')
    assert response.success, response.message
    traj = response.trajectory
    assert traj.objective == 'lin_aware' and traj.filter == 'slr'
    expected = optimizer.plan(scenario, optimizer.PlanSettings('lin_aware'))
    np.testing.assert_allclose(_covariances(traj), expected.planned_P, rtol=0, atol=1e-9)
    np.testing.assert_allclose(_means(traj), expected.states, rtol=0, atol=1e-9)
    # The promise differs from the nominal Riccati evolution (else this test proves nothing).
    assert np.max(np.abs(expected.planned_P - expected.evolution.P_post)) > 1e-3
    assert response.sum_trace_covariance == pytest.approx(expected.planned_sum_trace, abs=1e-9)
    assert 'slr filter' in response.message, response.message
    wait_until(lambda: len(graph.received['markers']) > published, TIMEOUT,
               what='the lin_aware markers')
    want = markers.plan_markers(expected.states, expected.planned_P, scenario.landmarks,
                                scenario.landmark_ids, scenario.goal, scenario.goal_radius,
                                'map', traj.header.stamp)
    got = graph.received['markers'][-1]
    ellipses = [(m.scale.x, m.scale.y) for m in got.markers if m.ns == 'covariance']
    assert ellipses and ellipses == [(m.scale.x, m.scale.y) for m in want.markers
                                     if m.ns == 'covariance']
    # Every other objective names the EKF.
    assert graph.plan(objective='tlqg').trajectory.filter == 'ekf'


def test_mirror_aware_request(graph):
    """The planner node serves ``objective: mirror_aware`` as the core plans it.

    paper_range_squared has no mirror (3 beacons off a line): the plan is lin_aware's.
    """
    scenario = load_scenario('paper_range_squared')
    response = graph.plan(objective='mirror_aware')
    assert response.success, response.message
    traj = response.trajectory
    assert traj.objective == 'mirror_aware' and traj.filter == 'slr'
    expected = optimizer.plan(scenario, optimizer.PlanSettings('mirror_aware'))
    assert response.objective_value == pytest.approx(expected.objective_value, abs=1e-9)
    np.testing.assert_allclose(_covariances(traj), expected.planned_P, rtol=0, atol=1e-9)


def test_lin_aware_quadrature_request_and_parameter(graph):
    """Check the quadrature: a request field (empty: the parameter).

    Bad values are refused naming the field, and the node's state is unchanged.
    """
    scenario = load_scenario('paper_range_squared')
    response = graph.plan(objective='lin_aware', lin_aware_quadrature='ut')
    assert response.success, response.message
    expected = optimizer.plan(scenario, optimizer.PlanSettings('lin_aware', quadrature='ut'))
    np.testing.assert_allclose(_covariances(response.trajectory), expected.planned_P,
                               rtol=0, atol=1e-9)
    gh = optimizer.plan(scenario, optimizer.PlanSettings('lin_aware'))
    assert np.max(np.abs(expected.planned_P - gh.planned_P)) > 1e-6
    bad = graph.plan(objective='lin_aware', lin_aware_quadrature='simpson')
    assert not bad.success and bad.solver_status == 'invalid_request'
    assert "lin_aware_quadrature = 'simpson'" in bad.message, bad.message
    (result,) = graph.node.set_parameters([Parameter('lin_aware_quadrature', value='simpson')])
    assert not result.successful and 'lin_aware_quadrature' in result.reason, result.reason
    assert graph.node.get_parameter('lin_aware_quadrature').value == 'gh'
    assert graph.node.settings.lin_aware_quadrature == 'gh'
    (result,) = graph.node.set_parameters([Parameter('lin_aware_quadrature', value='ut')])
    try:
        assert result.successful, result.reason
        response = graph.plan(objective='lin_aware')
        assert response.success, response.message
        np.testing.assert_allclose(_covariances(response.trajectory), expected.planned_P,
                                   rtol=0, atol=1e-9)
    finally:
        graph.node.set_parameters([Parameter('lin_aware_quadrature', value='gh')])


def test_initial_evaluates_without_optimizing(graph):
    scenario = load_scenario('paper_range_squared')
    response = graph.plan(objective='initial')
    assert response.success and response.solver_status == 'evaluated', response.message
    assert response.iterations == 0 and response.trajectory.objective == 'initial'
    np.testing.assert_allclose(np.reshape(response.trajectory.controls, (7, 2)),
                               scenario.initial_controls, atol=1e-15)
    expected = plan_result.evaluate(scenario, scenario.initial_controls)
    np.testing.assert_allclose(_covariances(response.trajectory), expected.evolution.P_post,
                               rtol=0, atol=1e-9)
    # A request's initial guess is what gets evaluated.
    guess = np.tile([0.5 / 7, 2.75 / 7], (7, 1))
    response = graph.plan(objective='initial', initial_guess=guess.reshape(-1).tolist())
    assert response.success, response.message
    np.testing.assert_allclose(_means(response.trajectory)[-1], [-1.0, 2.25], atol=1e-12)


def _published_after(graph, published):
    """Send a feasible sentinel evaluation; return the trajectories published since."""
    sentinel = graph.plan(objective='initial')
    assert sentinel.success, sentinel.message
    wait_until(lambda: sentinel.trajectory in graph.received['trajectory'], TIMEOUT,
               what='the sentinel plan')
    return graph.received['trajectory'][published:], sentinel


@pytest.mark.parametrize('guess, constraint', [
    ([1e6] * 14, 'control bound'),        # breaks ||u_t|| <= r_u by 10^6
    ([0.0] * 14, 'goal ball'),            # stays at the start: misses the goal ball
])
def test_infeasible_evaluation_is_not_a_success_nor_published(graph, guess, constraint):
    """An evaluated path that violates a constraint: success false, named, not published."""
    first = graph.plan(objective='initial')
    wait_until(lambda: first.trajectory in graph.received['trajectory'], TIMEOUT, what='a plan')
    published = len(graph.received['trajectory'])
    response = graph.plan(objective='initial', initial_guess=guess)
    assert not response.success, response.message
    assert response.solver_status == planner_node.INFEASIBLE, response.message
    assert constraint in response.message, response.message
    assert len(response.trajectory.beliefs) == 8  # the evaluation is still returned
    after, sentinel = _published_after(graph, published)
    assert after == [sentinel.trajectory]


def test_singular_evaluation_fails_with_a_clear_reason(graph):
    """K = 10000 and a 1e6 guess: the covariance recursion is singular; no LinAlgError."""
    request = Plan.Request(objective='initial', initial_guess=[1e6] * 20000)
    request.problem.horizon = 10000
    response = graph.call(graph.plan_client, request)
    assert not response.success and response.solver_status == 'failed', response.message
    assert 'LinAlgError' not in response.message and 'singular' in response.message
    assert 'control bound' in response.message, response.message


def test_evaluate_names_violated_constraints():
    """The core: a feasible path succeeds; an infeasible one names each broken constraint."""
    problem = load_scenario('paper_range_squared')
    assert plan_result.evaluate(problem, problem.initial_guess()).success
    bad = plan_result.evaluate(problem, np.full((7, 2), 1e6))
    assert not bad.success and bad.status == 'evaluated'
    assert 'control bound' in bad.message and 'goal ball' in bad.message, bad.message
    assert bad.constraint_violation > 1e12
    with pytest.raises(errors.ProblemError, match='singular.*control bound'):
        plan_result.evaluate(dataclasses.replace(problem, horizon=10000, initial_controls=None),
                             np.full((10000, 2), 1e6))


def _bad_requests():
    cases = []
    req = Plan.Request()
    req.problem.initial_covariance = [0.1, 0.0, 0.1]
    cases.append((req, 'problem.initial_covariance'))
    cases.append((Plan.Request(objective='foo'), "objective = 'foo'"))
    cases.append((Plan.Request(objective='og', og_measure='bar'), "og_measure = 'bar'"))
    req = Plan.Request()
    req.problem.initial_covariance = [1.0, 2.0, 2.0, 1.0]
    cases.append((req, 'problem.initial_covariance'))
    req = Plan.Request()
    req.problem.goal = [30.0, 0.0]
    cases.append((req, 'problem.goal'))
    req = Plan.Request()
    req.problem.start_mean = [0.0, 0.0, 0.0]
    cases.append((req, 'problem.start_mean'))
    req = Plan.Request()
    req.problem.motion_model = 'hovercraft'
    cases.append((req, "problem.motion_model = 'hovercraft'"))
    cases.append((Plan.Request(initial_guess=[0.1, 0.2, 0.3]), 'initial_guess'))
    cases.append((Plan.Request(time_limit=-1.0), 'time_limit'))
    return cases


def test_bad_requests_are_refused_and_the_node_keeps_serving(graph):
    published = len(graph.received['trajectory'])
    for request, field in _bad_requests():
        response = graph.call(graph.plan_client, request)
        assert not response.success
        assert response.solver_status == 'invalid_request'
        assert field in response.message, response.message
        assert len(response.trajectory.beliefs) == 0
    response = graph.plan(objective='tlqg')
    assert response.success, response.message
    wait_until(lambda: len(graph.received['trajectory']) == published + 1, TIMEOUT,
               what='the good plan published (the bad ones not)')


def test_solver_failure_is_reported_and_not_published(graph):
    first = graph.plan()  # something published first
    wait_until(lambda: first.trajectory in graph.received['trajectory'], TIMEOUT, what='a plan')
    published = len(graph.received['trajectory'])
    response = graph.plan(objective='tlqg', max_iterations=1)
    assert not response.success
    assert response.solver_status in plan_result.STATUSES and response.solver_status != 'converged'
    assert response.iterations <= 1 and len(response.trajectory.beliefs) == 8
    # A sentinel: the next good plan goes out on the same (reliable, in-order) writer, so a
    # publication of the failed one would arrive before it.
    sentinel = graph.plan(objective='initial')
    assert sentinel.success, sentinel.message
    wait_until(lambda: len(graph.received['trajectory']) > published, TIMEOUT,
               what='the sentinel plan')
    assert graph.received['trajectory'][published:] == [sentinel.trajectory]


def test_late_subscriber_gets_the_last_plan(graph):
    response = graph.plan(objective='og')
    assert response.success, response.message
    late = rclpy.create_node('late_subscriber', context=graph.node.context)
    got = {'trajectory': [], 'path': [], 'markers': []}
    try:
        late.create_subscription(BeliefTrajectory, planner_node.TRAJECTORY_TOPIC,
                                 got['trajectory'].append, planner_node.LATCHED_QOS)
        late.create_subscription(PathMsg, planner_node.PATH_TOPIC, got['path'].append,
                                 planner_node.LATCHED_QOS)
        late.create_subscription(MarkerArray, planner_node.MARKERS_TOPIC, got['markers'].append,
                                 planner_node.LATCHED_QOS)
        graph.executor.add_node(late)
        wait_until(lambda: all(got.values()), TIMEOUT, what='latched plan messages')
        # A sentinel: a newer plan on the same writers arrives after the whole latched
        # history, which must have been the latest plan only (depth 1).
        sentinel = graph.plan(objective='initial')
        assert sentinel.success, sentinel.message
        wait_until(lambda: all(len(v) >= 2 for v in got.values()), TIMEOUT,
                   what='the sentinel plan')
        assert [len(v) for v in got.values()] == [2, 2, 2]  # depth 1: the latest only
        assert got['trajectory'] == [response.trajectory, sentinel.trajectory]
        assert len(got['path'][0].poses) == 8 and got['path'][0].header.frame_id == 'map'
        assert got['markers'][0].markers[0].action == Marker.DELETEALL
    finally:
        graph.executor.remove_node(late)
        late.destroy_node()


def test_bad_parameters_are_refused_with_a_reason(graph):
    node = graph.node
    for name, value in (('horizon', 0), ('control_bound', -1.0), ('goal_radius', 0.0),
                        ('landmark_positions', [1.0, 2.0, 3.0]), ('motion_model', 'boat'),
                        ('default_og_measure', 'bogus'), ('max_iterations', 0)):
        (result,) = node.set_parameters([Parameter(name, value=value)])
        assert not result.successful and name in result.reason, (name, result.reason)
    (result,) = node.set_parameters([Parameter('horizon', value=2.5)])  # wrong type
    assert not result.successful and result.reason
    assert node.get_parameter('horizon').value == 7
    assert node.get_parameter('control_bound').value == 0.8
    # Through the parameter service, as `ros2 param set` does.
    client = graph.client.create_client(SetParameters, '/planner/set_parameters')
    try:
        assert client.wait_for_service(timeout_sec=TIMEOUT)
        request = SetParameters.Request(
            parameters=[Parameter('control_bound', value=-1.0).to_parameter_msg()])
        (result,) = graph.call(client, request).results
        # Refused by the descriptor's range (rclpy's wording), naming the parameter.
        assert not result.successful and 'control_bound' in result.reason, result.reason
        assert '-1.0' in result.reason, result.reason
    finally:
        graph.client.destroy_client(client)
    response = graph.plan()
    assert response.success and response.trajectory.problem.control_bound == 0.8


def test_out_of_range_parameters_are_refused_before_use(graph):
    """Refuse values that used to be accepted and broke later plans (or overflowed).

    The reason names the parameter and is bounded; the node keeps its settings and serves.
    """
    node = graph.node
    before = {name: node.get_parameter(name).value for name in planner_settings.PARAMETER_TYPES}
    big = 1e308
    for name, value in (
            ('landmark_ids', [-1, 1, 2]),                 # negative: not a uint32 id
            ('landmark_ids', [2**32 + 5, 1, 2]),          # was published as id 5
            ('landmark_ids', [2**31, 1, 2]),              # not an int32 RViz marker id
            ('horizon', 2**62), ('horizon', 10001),
            ('process_noise', [big, 0.0, 0.0, big]),
            ('initial_covariance', [2e6, 0.0, 0.0, 1.0]),
            ('control_weight', [2e6, 0.0, 0.0, 1.0]),
            ('measurement_noise', big), ('measurement_noise', 1e-300),
            ('distance_noise_coeff', big), ('control_bound', 2e6), ('goal_radius', 2e6),
            ('start_mean', [2e6, 0.0]), ('goal', [0.0, -2e6]),
            ('landmark_positions', [1e7, 0.0, 1.0, 1.0, 2.0, 2.0]),
            ('initial_path', [2e6] + [0.0] * 13),
            ('max_iterations', 10**9), ('time_limit', 1e9),
            ('frame_id', 'f' * 100_000)):
        (result,) = node.set_parameters([Parameter(name, value=value)])
        assert not result.successful, (name, value)
        assert name in result.reason, (name, result.reason)
        assert len(result.reason) < 1000, (name, len(result.reason))
    # 201 landmarks (ids and positions set together) exceed MAX_LANDMARKS.
    result = node.set_parameters_atomically([
        Parameter('landmark_ids', value=list(range(201))),
        Parameter('landmark_positions', value=[float(v) for v in range(402)])])
    assert not result.successful and 'landmark' in result.reason, result.reason
    after = {name: node.get_parameter(name).value for name in planner_settings.PARAMETER_TYPES}
    assert after == before
    response = graph.plan()
    assert response.success, response.message
    assert [lm.id for lm in response.trajectory.problem.landmarks] == [0, 1, 2]


def test_parameter_descriptors_carry_the_ranges(graph):
    from og_planner.core.models import problem as core_problem
    (horizon, noise) = graph.node.describe_parameters(['horizon', 'measurement_noise'])
    assert (horizon.integer_range[0].from_value, horizon.integer_range[0].to_value) == (
        1, core_problem.MAX_HORIZON)
    assert noise.floating_point_range[0].to_value == core_problem.MAX_VARIANCE
    assert '1e6' in noise.additional_constraints


def _out_of_range_requests():
    from og_interfaces_msgs.msg import Landmark
    cases = []

    def with_problem(**fields):
        req = Plan.Request()
        for key, value in fields.items():
            setattr(req.problem, key, value)
        return req

    def landmarks(ids, xy=None):
        out = []
        for i, lid in enumerate(ids):
            lm = Landmark()
            lm.id = lid
            lm.position.x, lm.position.y = xy[i] if xy else (float(i), 1.0)
            out.append(lm)
        return out

    cases.append((with_problem(horizon=20_000), 'problem.horizon'))
    cases.append((with_problem(process_noise=[1e308, 0.0, 0.0, 1e308]), 'problem.process_noise'))
    cases.append((with_problem(initial_covariance=[1e7, 0.0, 0.0, 1.0]),
                  'problem.initial_covariance'))
    cases.append((with_problem(measurement_noise=1e308), 'problem.measurement_noise'))
    cases.append((with_problem(distance_noise_coeff=1e308), 'problem.distance_noise_coeff'))
    cases.append((with_problem(control_bound=1e7), 'problem.control_bound'))
    cases.append((with_problem(goal_radius=1e7), 'problem.goal_radius'))
    cases.append((with_problem(start_mean=[1e7, 0.0]), 'problem.start_mean'))
    cases.append((with_problem(landmarks=landmarks([2**32 - 1, 1, 2])), 'problem.landmarks'))
    cases.append((with_problem(landmarks=landmarks([0, 1, 1])), 'problem.landmarks'))
    cases.append((with_problem(landmarks=landmarks(range(201))), 'problem.landmarks'))
    cases.append((with_problem(landmarks=landmarks([0, 1], [(1e7, 0.0), (1.0, 1.0)])),
                  'problem.landmarks'))
    cases.append((Plan.Request(max_iterations=10**7), 'max_iterations'))
    cases.append((Plan.Request(time_limit=1e6), 'time_limit'))
    cases.append((Plan.Request(initial_guess=[1e7] * 14), 'initial_guess'))
    cases.append((Plan.Request(objective='x' * 100_000), 'objective'))
    return cases


def test_out_of_range_requests_are_refused_naming_the_field(graph):
    published = len(graph.received['trajectory'])
    for request, field in _out_of_range_requests():
        response = graph.call(graph.plan_client, request)
        assert response.solver_status == 'invalid_request', (field, response.message)
        assert field in response.message, response.message
        assert len(response.message) < 1000, (field, len(response.message))
        assert len(response.trajectory.beliefs) == 0
    response = graph.plan(objective='tlqg')
    assert response.success, response.message
    assert response.trajectory.problem == conversions.problem_to_msg(
        load_scenario('paper_range_squared'))
    wait_until(lambda: len(graph.received['trajectory']) == published + 1, TIMEOUT,
               what='the good plan published (the refused ones not)')


def test_huge_bad_values_give_bounded_messages_and_log_lines(graph, capfd):
    """A refused 10^6-element initial guess used to log (and answer) a 5 MB line."""
    capfd.readouterr()
    huge = [float('nan')] + [0.1] * (10**6 - 1)
    response = graph.plan(initial_guess=huge)
    assert response.solver_status == 'invalid_request' and 'initial_guess' in response.message
    assert len(response.message) < 1000, len(response.message)
    request = Plan.Request()
    request.problem.start_mean = [float('nan')] * 10**5
    response = graph.call(graph.plan_client, request)
    assert 'problem.start_mean' in response.message and len(response.message) < 1000
    # The warnings are written by rcutils to stderr (fd 2) before the response is sent.
    err = capfd.readouterr().err
    assert 'initial_guess' in err and 'problem.start_mean' in err, err[-2000:]
    assert max(len(line) for line in err.splitlines()) < 2000


def test_good_parameters_change_the_default_problem(graph):
    node = graph.node
    initial_path = list(node.get_parameter('initial_path').value)
    try:
        # An integer for a double parameter is accepted as a double.
        assert node.set_parameters([Parameter('goal_radius', value=1)])[0].successful
        assert node.get_parameter('goal_radius').value == 1.0
        # A new horizon drops the 7-step initial path (reset to a straight line).
        assert node.set_parameters([Parameter('horizon', value=9)])[0].successful
        assert list(node.get_parameter('initial_path').value) == []
        response = graph.plan(objective='initial')
        assert response.success, response.message
        assert len(response.trajectory.beliefs) == 10
        assert response.trajectory.problem.goal_radius == 1.0
        np.testing.assert_allclose(_means(response.trajectory)[-1], [-1.0, 2.25], atol=1e-12)
    finally:
        result = node.set_parameters_atomically([
            Parameter('goal_radius', value=0.1), Parameter('horizon', value=7),
            Parameter('initial_path', value=initial_path)])
        assert result.successful, result.reason
    assert graph.plan().trajectory.problem == conversions.problem_to_msg(
        load_scenario('paper_range_squared'))


def test_parameters_are_described(graph):
    descriptors = graph.node.describe_parameters(list(planner_settings.PARAMETER_TYPES))
    for d in descriptors:
        assert d.description, d.name
        assert d.type == planner_settings.PARAMETER_TYPES[d.name].value, d.name


# -- the installed executable --------------------------------------------------------------

def _installed():
    try:
        find_executable('og_planner', 'planner_node')
    except ExecutableNotFoundError:
        pytest.skip('planner_node not installed (run scripts/setup.sh)')
    from og_planner.demo.cli import default_params_file
    installed = default_params_file()  # share/og_planner/config/paper_range_squared.yaml
    assert installed is not None, 'config/paper_range_squared.yaml is not installed'
    return installed


@pytest.mark.graph  # starts the installed executable
def test_executable_with_params_file_stops_cleanly(tmp_path):
    installed = _installed()
    # The installed file, with two values changed to see that both sections are read.
    text = installed.read_text()
    assert 'goal_radius: 0.1 ' in text and 'default_objective: tlqg' in text
    params = tmp_path / 'params.yaml'
    params.write_text(text.replace('goal_radius: 0.1 ', 'goal_radius: 0.15 ')
                      .replace('default_objective: tlqg', 'default_objective: og'))
    with allocate_domain_id() as lease:
        proc = start_node('og_planner', 'planner_node', lease.domain_id,
                          ['--ros-args', '--params-file', str(params)],
                          log_path=tmp_path / 'planner.log')
        try:
            wait_until(lambda: 'ready' in proc.output() or not proc.running(), 20,
                       what='planner_node ready')
            assert proc.running(), proc.output()
            assert ('K = 7, r_g = 0.15, 3 landmarks, initial path given, '
                    "default objective 'og'") in proc.output(), proc.output()
            proc.popen.send_signal(signal.SIGINT)
            proc.popen.wait(timeout=TIMEOUT)
            assert proc.popen.returncode == 0, proc.output()
        finally:
            proc.stop()
        # Refused by the descriptor's range (rclpy) and by the core's checks: exit 1 with
        # the parameter named.
        for i, (override, expected) in enumerate([
                ('horizon:=0', 'horizon out of range'),
                ('horizon:=4611686018427387904', 'horizon out of range'),
                ('landmark_ids:=[-1,1,2]', 'landmark_ids = [-1, 1, 2]'),
                ('landmark_ids:=[4294967301,1,2]', 'landmark_ids = [4294967301, 1, 2]')]):
            bad = start_node('og_planner', 'planner_node', lease.domain_id,
                             ['--ros-args', '--params-file', str(params), '-p', override],
                             log_path=tmp_path / f'bad{i}.log')
            try:
                bad.popen.wait(timeout=20)
                assert bad.popen.returncode == 1, bad.output()
                assert expected in bad.output(), bad.output()
            finally:
                bad.stop()


def test_refusals_are_reported_in_diagnostics(graph):
    """Show a refused request and a refused parameter change in /diagnostics.

    Counts and the last reason, bounded; the next good request turns the level back to OK.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    statuses = []
    sub = graph.client.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda m: statuses.extend(s for s in m.status if s.name.endswith(': planner')), 10)
    try:
        wait_until(lambda: statuses, TIMEOUT, what='a planner diagnostics status')
        before = {kv.key: int(kv.value) for kv in statuses[-1].values
                  if kv.key.startswith('refused ')}
        bad = Plan.Request(objective='tlqg')
        bad.problem.initial_covariance = [0.1, 0.0, 0.1]
        assert not graph.call(graph.plan_client, bad).success
        # (A value outside a descriptor's range is refused by rclpy before the node's
        # callback, unrecorded: use one the node's validator refuses.)
        (result,) = graph.node.set_parameters([Parameter('default_og_measure', value='bogus')])
        assert not result.successful

        def reported():
            values = {kv.key: kv.value for kv in statuses[-1].values}
            return (int(values['refused requests']) == before['refused requests'] + 1
                    and int(values['refused parameters']) == before['refused parameters'] + 1
                    and values)
        values = wait_until(reported, TIMEOUT, what='the refusals in /diagnostics')
        assert values['last refusal'].startswith('parameters: ')
        assert 'default_og_measure' in values['last refusal']
        assert any(s.level == DiagnosticStatus.WARN and 'initial_covariance' in s.message
                   for s in statuses)
        assert graph.plan(objective='tlqg').success
        wait_until(lambda: statuses[-1].level == DiagnosticStatus.OK, TIMEOUT,
                   what='level OK after a served plan')
    finally:
        graph.client.destroy_subscription(sub)


# -- obstacles (issue 18) -------------------------------------------------------------------

def _room_obstacles():
    """Return a pillar and a wall away from the paper's path (a disc, a polygon).

    Both 0.9 m wide: no step of the paper's ``r_u = 0.8`` can jump them, even a point robot's.
    """
    from og_interfaces_msgs.msg import Obstacle
    return [Obstacle(type=Obstacle.DISC, center_x=1.5, center_y=-1.5, radius=0.45),
            Obstacle(type=Obstacle.POLYGON,
                     vertices=[-4.1, -1.0, -3.2, -1.0, -3.2, 2.5, -4.1, 2.5])]


def test_a_room_with_obstacles_plans_through_the_service(graph):
    request = Plan.Request(objective='tlqg')
    request.problem.obstacles = _room_obstacles()
    request.problem.robot_radius = 0.05
    count = len(graph.received['markers'])
    response = graph.call(graph.plan_client, request)
    assert response.success, response.message
    problem = response.trajectory.problem
    # The problem reached the core and comes back with the plan, exactly.
    assert list(problem.obstacles) == list(request.problem.obstacles)
    assert problem.robot_radius == 0.05 and problem.collision_probability == 0.05
    core = conversions.trajectory_from_msg(response.trajectory)[0]
    assert len(core.obstacle_map().obstacles) == 2
    clearance = core.obstacle_map().clearance(_means(response.trajectory)[1:, :2]).min()
    assert f'2 obstacles: min clearance of the planned means {clearance:.4g} m' in \
        response.message, response.message
    # The markers draw them (ids = obstacle index, map frame).
    wait_until(lambda: len(graph.received['markers']) > count, TIMEOUT, what='the markers')
    drawn = [m for m in graph.received['markers'][-1].markers if m.ns == markers.NS_OBSTACLES]
    assert [(m.id, m.type, m.header.frame_id) for m in drawn] == [
        (0, Marker.CYLINDER, 'map'), (1, Marker.TRIANGLE_LIST, 'map')]
    # The same problem through the node's parameters: an empty request plans it.
    node = graph.node
    try:
        result = node.set_parameters_atomically([
            Parameter('obstacle_discs', value=[1.5, -1.5, 0.45]),
            Parameter('obstacle_polygon_sizes', value=[4]),
            Parameter('obstacle_polygon_vertices',
                      value=[-4.1, -1.0, -3.2, -1.0, -3.2, 2.5, -4.1, 2.5]),
            Parameter('robot_radius', value=0.05)])
        assert result.successful, result.reason
        again = graph.plan(objective='tlqg')
        assert again.success, again.message
        assert again.trajectory.problem == problem
    finally:
        result = node.set_parameters_atomically([
            Parameter('obstacle_discs', Parameter.Type.DOUBLE_ARRAY, []),
            Parameter('obstacle_polygon_sizes', Parameter.Type.INTEGER_ARRAY, []),
            Parameter('obstacle_polygon_vertices', Parameter.Type.DOUBLE_ARRAY, []),
            Parameter('robot_radius', value=0.0)])
        assert result.successful, result.reason
    assert not graph.plan().trajectory.problem.obstacles


def test_bad_obstacles_are_refused_naming_the_field_and_the_node_keeps_serving(graph):
    from og_interfaces_msgs.msg import Obstacle
    cases = []
    for bad, field in ((Obstacle(type=Obstacle.POLYGON, vertices=[0.0, 3.0, 1.0, 3.0, 1.0]),
                        'problem.obstacles[2].vertices'),
                       (Obstacle(type=9), 'problem.obstacles[2].type'),
                       (Obstacle(type=Obstacle.DISC, center_x=-1.5, center_y=-0.5, radius=0.1),
                        'problem.start_mean')):
        request = Plan.Request()
        request.problem.obstacles = _room_obstacles() + [bad]
        cases.append((request, field))
    request = Plan.Request()
    request.problem.obstacles = [Obstacle()] * 501
    cases.append((request, 'problem.obstacles: 501 obstacles'))
    request = Plan.Request()
    request.problem.collision_probability = 0.6
    cases.append((request, 'problem.collision_probability'))
    request = Plan.Request()  # a 0.1 m wall: one step of r_u = 0.8 can jump it
    request.problem.obstacles = [Obstacle(type=Obstacle.POLYGON,
                                          vertices=[-3.4, -1.0, -3.3, -1.0, -3.3, 2.5, -3.4, 2.5])]
    cases.append((request, 'problem.control_bound = 0.8: one step can move 0.8 m, which can '
                           'jump over obstacles[0]'))
    for request, field in cases:
        response = graph.call(graph.plan_client, request)
        assert not response.success and response.solver_status == 'invalid_request'
        assert field in response.message, response.message
    assert graph.plan().success
    # A bad obstacle parameter is refused naming it; the default problem is unchanged.
    result = graph.node.set_parameters([Parameter('obstacle_discs', value=[0.0, 0.0])])
    assert not result[0].successful and 'obstacle_discs' in result[0].reason
    assert not graph.plan().trajectory.problem.obstacles


def test_a_plan_through_the_service_keeps_clear_of_the_walls(graph):
    """End to end: the room of test_obstacle_planning (a door, a pillar), K = 20.

    Planned without its obstacles the T-LQG path cuts through the wall (clearance < 0);
    with them, sent through the service, every planned mean keeps clear (the chance
    constraints of the planning stream hold).
    """
    from test_obstacle_planning import room as door_room
    problem = door_room(K=20)
    request = Plan.Request(objective='tlqg', problem=conversions.problem_to_msg(problem),
                           initial_guess=[float(v) for v in problem.initial_controls.ravel()])
    response = graph.call(graph.plan_client, request, timeout=30.0)
    assert response.success, response.message
    means = _means(response.trajectory)[1:, :2]
    assert problem.obstacle_map().clearance(means).min() > 0.0
    assert '3 obstacles: min clearance of the planned means' in response.message
    assert 'chance constraints: margin' in response.message, response.message
    # The same request without the obstacles (the node has none): through the wall.
    request.problem.obstacles = []
    free = graph.call(graph.plan_client, request, timeout=30.0)
    assert free.success, free.message
    assert problem.obstacle_map().clearance(_means(free.trajectory)[1:, :2]).min() < 0.0
    assert 'obstacles' not in free.message
