"""The diff-drive robot through the real graph in lockstep (issue 17).

planner_node, sim_robot_node and tracker_node on the unicycle scenarios (``diff_drive_range``:
range beacons; ``diff_drive_range_bearing``: range and heading-relative bearing of beacons with
uncertain positions). With the simulation's noises off and the robot started off the plan, the
tracker's estimates and covariances equal the core's closed loop
(``test_graph_cross_process._core_replay``: the same filter, the same LQG feedback along the
linearized unicycle) to 1e-9, for every filter; the plan service's covariances equal the core's
for the plan's controls.

The planner solves each scenario's T-LQG plan once (``quiet_plan``, module scope): the tests
read it. It was solved once per test (4 solves of SLSQP on K = 100 per scenario), which under
the stress test's load was where "no answer to plan (tlqg) within 60 s" came from.
"""
import numpy as np
import pytest

pytest.importorskip('og_interfaces_msgs.srv')

from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.plan_result import evaluate
from og_planner.demo.graph import DemoGraph
from og_planner.ros.conversions import trajectory_from_msg

SCENARIOS = ('diff_drive_range', 'diff_drive_range_bearing')


def _cov(belief):
    n = len(belief.mean)
    return np.reshape(belief.covariance, (n, n))


@pytest.fixture(scope='module', params=SCENARIOS)
def quiet_graph(request, tmp_path_factory, graph_timeouts):
    """Start the graph on a diff-drive scenario with the simulation's noises off."""
    problem = load_scenario(request.param)
    g = DemoGraph.for_problem(problem, tmp_path_factory.mktemp(request.param),
                              sim={'simulate_noise': False}, **graph_timeouts)
    try:
        yield problem, g
    finally:
        g.close()


@pytest.fixture(scope='module')
def quiet_plan(quiet_graph):
    """Return the planner node's ``tlqg`` plan of the graph's scenario (one solve each)."""
    problem, graph = quiet_graph
    return problem, graph, graph.client.plan('tlqg')


def test_planned_covariances_equal_the_core(quiet_plan):
    """The plan's beliefs are the core's for its controls (1e-9); its objective the core's plan's.

    The optimizer's iterates may differ in the last bits across processes (the problem
    travels through parameters and messages), so the solutions are compared loosely.
    """
    problem, _, response = quiet_plan
    assert response.success, response.message
    _, states, covs, controls = trajectory_from_msg(response.trajectory)
    ev = evaluate(problem, controls)
    assert covs.shape == ev.evolution.P_post.shape == (problem.horizon + 1, 3, 3)
    assert np.max(np.abs(covs - ev.evolution.P_post)) <= 1e-9
    assert np.max(np.abs(states - ev.states)) <= 1e-9
    assert abs(response.sum_trace_covariance - ev.sum_trace) <= 1e-9
    expected = plan(problem, PlanSettings('tlqg'))
    assert abs(response.sum_trace_covariance - expected.sum_trace) <= 1e-6 * expected.sum_trace


@pytest.mark.parametrize('filter_name', ('ekf', 'iekf', 'slr'))
def test_lockstep_execution_equals_the_core_closed_loop(quiet_plan, filter_name):
    """Robot started 10 cm and 0.1 rad off the plan: innovations are not zero."""
    from og_interfaces_msgs.srv import ResetRobot
    from test_graph_cross_process import _core_replay, _set_tracker_parameters

    problem, graph, response = quiet_plan
    client = graph.client
    assert response.success, response.message
    x0 = problem.start_mean + np.array([0.1, -0.08, 0.1])
    results = _set_tracker_parameters(graph, filter=filter_name)
    assert all(r.successful for r in results), [r.reason for r in results]
    try:
        reset = client._wait(client.reset_client.call_async(
            ResetRobot.Request(state=x0.tolist(), seed=-1)), 'reset_robot')
        assert reset.success, reset.message
        result = client.execute(response.trajectory)
    finally:
        results = _set_tracker_parameters(graph, filter='auto')
        assert all(r.successful for r in results), [r.reason for r in results]
    assert result.success, result.message
    assert result.filter == filter_name, result.message
    means = np.array([b.mean for b in result.executed_beliefs])
    covs = np.array([_cov(b) for b in result.executed_beliefs])
    want_means, want_covs = _core_replay(problem, response.trajectory, x0, filter=filter_name)
    assert means.shape == want_means.shape == (problem.horizon + 1, 3)
    assert np.max(np.abs(means - want_means)) <= 1e-9
    assert np.max(np.abs(covs - want_covs)) <= 1e-9
