"""The real graph across processes: planner_node, sim_robot_node, tracker_node.

Checks (issue 4): the plan service's covariances equal the core library's; with the
simulation's noises off the executed EKF covariance equals the planned P⁺ (one shared
linearization); (issue 11) the tracker's IEKF equals the core's closed loop, and a
lin_aware plan runs the SLR filter it names; with noise, over 50 seeded runs, the mean NEES
per step lies inside the 99 % chi-square band; a bad request gets success=false naming the
field, and the node then serves a good request.
"""
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip('og_interfaces_msgs.srv')

from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.estimation.consistency import mean_nees_band, nees
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.models.scenarios import load_scenario

from og_planner.demo.graph import DemoGraph

SCENARIO = 'paper_range_squared'


def _cov(belief):
    n = len(belief.mean)
    return np.reshape(belief.covariance, (n, n))


@pytest.fixture(scope='module')
def quiet_graph(tmp_path_factory, graph_timeouts):
    """Start the paper's first scenario with the simulation's noises off."""
    g = DemoGraph.for_problem(load_scenario(SCENARIO), tmp_path_factory.mktemp("quiet"),
                              sim={'simulate_noise': False}, **graph_timeouts)
    try:
        yield g
    finally:
        g.close()


def test_planned_covariances_equal_core(quiet_graph):
    problem = load_scenario(SCENARIO)
    for objective, measure in (('tlqg', ''), ('og', 'condition_number')):
        response = quiet_graph.client.plan(objective, measure)
        assert response.success, response.message
        expected = plan(problem, PlanSettings(objective, measure or None))
        got = np.array([_cov(b) for b in response.trajectory.beliefs])
        assert got.shape == expected.evolution.P_post.shape
        assert np.max(np.abs(got - expected.evolution.P_post)) <= 1e-9
        assert abs(response.sum_trace_covariance - expected.sum_trace) <= 1e-9


def test_zero_noise_execution_equals_plan(quiet_graph):
    for objective, measure in (('initial', ''), ('tlqg', ''), ('og', 'condition_number')):
        response = quiet_graph.client.plan(objective, measure)
        assert response.success, response.message
        quiet_graph.client.reset(seed=0)
        result = quiet_graph.client.execute(response.trajectory)
        assert result.success, result.message
        planned = np.array([_cov(b) for b in response.trajectory.beliefs])
        executed = np.array([_cov(b) for b in result.executed_beliefs])
        assert executed.shape == planned.shape
        assert np.max(np.abs(executed - planned)) <= 1e-9, objective
        means_planned = np.array([b.mean for b in response.trajectory.beliefs])
        means_exec = np.array([b.mean for b in result.executed_beliefs])
        assert np.max(np.abs(means_exec - means_planned)) <= 1e-9
        assert np.allclose(result.planned_traces, np.trace(planned, axis1=1, axis2=2), atol=1e-12)


def _set_tracker_parameters(graph, **values):
    """Set tracker parameters through its parameter service (what ``ros2 param set`` does)."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    node = graph.client.node
    client = node.create_client(SetParameters, '/tracker/set_parameters')
    try:
        assert client.wait_for_service(timeout_sec=graph.client.timeout)
        request = SetParameters.Request(parameters=[
            Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        results = graph.client._wait(client.call_async(request), 'set_parameters').results
    finally:
        node.destroy_client(client)
    return results


def _core_replay(problem, plan_msg, x0_true, components=None, **filter_options):
    """Run the core's closed loop against the noise-free robot started at ``x0_true``.

    ClosedLoop: the filter and the LQR feedback of the tracker. ``components``: a list that
    receives ``(belief_components, ambiguous)`` of every step (the prior first).
    """
    from og_planner.core.execution.record import belief_components
    from og_planner.ros.conversions import trajectory_from_msg
    from og_planner.core.execution.closed_loop import ClosedLoop
    from og_planner.core.estimation.ekf import BeliefEKF
    from og_planner.core.execution.lqg import LQGTracker
    from og_planner.core.planning.feedback import resolve_weight
    from og_planner.core.planning.feedback import (
        DEFAULT_LQR_CONTROL_WEIGHT,
        DEFAULT_LQR_STATE_WEIGHT,
    )
    from og_planner.core.execution.simulation import RobotSimulator

    _, states, covs, controls = trajectory_from_msg(plan_msg)
    motion = problem.motion()
    sim = RobotSimulator(problem, simulate_noise=False)
    sim.reset(state=x0_true)
    if filter_options.get('filter') in ('gsf', 'pf'):  # the tracker's: one run, seed 0
        from og_planner.core.estimation.beliefs import make_belief

        belief = BeliefEKF.from_batch(make_belief(
            motion, problem.observation(), states[0], covs[0], problem.process_noise,
            filter=filter_options['filter'], seeds=[0]))
    else:
        belief = BeliefEKF(motion, problem.observation(), states[0], covs[0],
                           problem.process_noise, **filter_options)
    loop = ClosedLoop(
        belief,
        LQGTracker(motion, states, controls,
                   resolve_weight(DEFAULT_LQR_STATE_WEIGHT, motion.n_x, 'w'),
                   resolve_weight(DEFAULT_LQR_CONTROL_WEIGHT, motion.n_u, 'w'),
                   problem.control_bound))
    means, cov = [loop.x], [loop.P]
    record = components if components is not None else []
    record.append((belief_components(belief), False))
    for t in range(loop.horizon):
        u = loop.control(t)
        outcome = loop.update_from(u, sim.step(u).measurement)
        means.append(loop.x)
        cov.append(loop.P)
        record.append((belief_components(belief), bool(outcome.ambiguous)))
    return np.array(means), np.array(cov)


def test_tracker_iekf_equals_the_core_closed_loop(quiet_graph):
    """Issue 11: ``ros2 param set /tracker filter iekf`` runs the core's IEKF.

    The robot (noise off) starts off the plan, so the innovations are not zero and the
    IEKF is not the EKF; the tracker's estimates and covariances equal the core's closed
    loop with the IEKF to 1e-9.
    """
    from og_interfaces_msgs.srv import ResetRobot

    problem = load_scenario(SCENARIO)
    client = quiet_graph.client
    response = client.plan('tlqg')
    assert response.success, response.message
    x0 = problem.start_mean + np.array([0.3, -0.25])
    results = _set_tracker_parameters(quiet_graph, filter='iekf', iekf_max_iterations=15,
                                      iekf_tolerance=1e-11)
    assert all(r.successful for r in results), [r.reason for r in results]
    try:
        reset = client._wait(client.reset_client.call_async(
            ResetRobot.Request(state=x0.tolist(), seed=-1)), 'reset_robot')
        assert reset.success, reset.message
        result = client.execute(response.trajectory)
    finally:
        results = _set_tracker_parameters(quiet_graph, filter='auto', iekf_max_iterations=20,
                                          iekf_tolerance=1e-10)
        assert all(r.successful for r in results), [r.reason for r in results]
    assert result.success, result.message
    assert result.filter == 'iekf', result.message
    means = np.array([b.mean for b in result.executed_beliefs])
    covs = np.array([_cov(b) for b in result.executed_beliefs])
    want_means, want_covs = _core_replay(problem, response.trajectory, x0, filter='iekf',
                                         iekf_max_iterations=15, iekf_tolerance=1e-11)
    assert np.max(np.abs(means - want_means)) <= 1e-9
    assert np.max(np.abs(covs - want_covs)) <= 1e-9
    ekf_means, _ = _core_replay(problem, response.trajectory, x0)
    assert np.max(np.abs(ekf_means - want_means)) > 1e-6  # the IEKF ran, not the EKF


def test_tracker_gsf_equals_the_core_closed_loop(quiet_graph):
    """Issue 22: ``filter gsf`` runs the core's Gaussian-sum filter in the tracker.

    The robot (noise off) starts off the plan, so the Gaussian sum splits and is not the
    EKF; the published estimates and covariances (the mixture's moments) equal the core's
    closed loop with the Gaussian sum to 1e-9, in lockstep; so do the components published
    on ``executed_belief`` and returned in the result at every step (weights, means,
    covariances, heaviest first) and the ambiguity flag.
    """
    from og_interfaces_msgs.msg import BeliefState
    from og_interfaces_msgs.srv import ResetRobot

    from og_planner.ros.conversions import components_from_msg

    problem = load_scenario(SCENARIO)
    client = quiet_graph.client
    response = client.plan('tlqg')
    assert response.success, response.message
    x0 = problem.start_mean + np.array([0.3, -0.25])
    results = _set_tracker_parameters(quiet_graph, filter='gsf')
    assert all(r.successful for r in results), [r.reason for r in results]
    published = []
    node = client.node
    subscription = node.create_subscription(BeliefState, 'executed_belief', published.append, 100)
    try:
        # Matched before the prior is published (volatile: it would be lost otherwise).
        assert quiet_graph.spin_until(lambda: subscription.get_publisher_count() >= 1, 10.0)
        reset = client._wait(client.reset_client.call_async(
            ResetRobot.Request(state=x0.tolist(), seed=-1)), 'reset_robot')
        assert reset.success, reset.message
        result = client.execute(response.trajectory)
        # Every belief (K + 1) taken from the subscription's queue.
        quiet_graph.spin_until(lambda: len(published) >= len(result.executed_beliefs), 10.0)
    finally:
        node.destroy_subscription(subscription)
        results = _set_tracker_parameters(quiet_graph, filter='auto')
        assert all(r.successful for r in results), [r.reason for r in results]
    assert result.success, result.message
    assert result.filter == 'gsf', result.message
    means = np.array([b.mean for b in result.executed_beliefs])
    covs = np.array([_cov(b) for b in result.executed_beliefs])
    want = []
    want_means, want_covs = _core_replay(problem, response.trajectory, x0, want, filter='gsf')
    assert np.max(np.abs(means - want_means)) <= 1e-9
    assert np.max(np.abs(covs - want_covs)) <= 1e-9
    ekf_means, _ = _core_replay(problem, response.trajectory, x0)
    assert np.max(np.abs(ekf_means - want_means)) > 1e-6  # the Gaussian sum split
    # The components, per step, on the topic and in the result.
    assert [b.step for b in published] == list(range(len(want)))
    assert max(w.size for (w, _m, _P), _a in want) >= 2  # a mixture at some step
    for beliefs in (published, result.executed_beliefs):
        for belief, ((w, m, P), ambiguous) in zip(beliefs, want, strict=True):
            got_w, got_m, got_P = components_from_msg(belief)
            assert got_w.shape == w.shape, (belief.step, got_w, w)
            assert np.max(np.abs(got_w - w)) <= 1e-9
            assert np.max(np.abs(got_m - m)) <= 1e-9
            assert np.max(np.abs(got_P - P)) <= 1e-9
            assert belief.ambiguous == ambiguous, belief.step


def test_bad_tracker_filter_parameters_are_refused(quiet_graph):
    for name, value in (('filter', 'ukf'), ('iekf_max_iterations', 0),
                        ('iekf_tolerance', float('nan'))):
        (result,) = _set_tracker_parameters(quiet_graph, **{name: value})
        assert not result.successful and name in result.reason, result.reason


def test_lin_aware_executes_with_the_filter_it_names(quiet_graph):
    """Issue 11: the lin_aware plan names ``slr``; the tracker (``filter: auto``) runs it.

    With the noise off its executed beliefs equal the core's zero-noise closed loop with
    the SLR filter (1e-9). They equal the plan's promised covariances at t = 0 and t = 1
    only: by design (docs/LINEARIZATION_AWARE.md §5) the plan regresses over the
    conservative spread P⁻ + D⁻ around the nominal path, the filter over its own P⁻ around
    its estimate, which the SLR update moves off the nominal even without noise; at t = 1
    the two coincide (D⁻_1 = 0, x̂⁻_1 = x^p_1).
    """
    from og_planner.core.evaluation.monte_carlo import simulate_run

    problem = load_scenario(SCENARIO)
    response = quiet_graph.client.plan('lin_aware')
    assert response.success, response.message
    traj = response.trajectory
    assert traj.filter == 'slr'
    expected = plan(problem, PlanSettings('lin_aware'))
    planned = np.array([_cov(b) for b in traj.beliefs])
    assert np.max(np.abs(planned - expected.planned_P)) <= 1e-9
    assert abs(response.sum_trace_covariance - expected.planned_sum_trace) <= 1e-9
    quiet_graph.client.reset(seed=0)
    result = quiet_graph.client.execute(traj)
    assert result.success, result.message
    assert result.filter == 'slr', result.message
    executed = np.array([_cov(b) for b in result.executed_beliefs])
    means = np.array([b.mean for b in result.executed_beliefs])
    core = simulate_run(problem, expected.states, expected.controls, expected.planned_P,
                        ExecutionSettings(filter='slr'), simulate_noise=False)
    assert np.max(np.abs(executed - core.covariances)) <= 1e-9
    assert np.max(np.abs(means - core.estimates)) <= 1e-9
    assert np.max(np.abs(executed[:2] - planned[:2])) <= 1e-9


def test_demo_runs_the_lin_aware_plan_with_its_filter(quiet_graph):
    """og-demo's run_plans: the lin_aware plan names slr and the tracker ran slr."""
    from og_planner.demo.graph import DEFAULT_PLANS, run_plans

    (result,) = run_plans(quiet_graph.client, plans=DEFAULT_PLANS[-1:])
    assert result.success and result.executed_success, result
    assert (result.label, result.filter, result.executed_filter) == ('lin_aware', 'slr', 'slr')


def test_empty_goal_executes_latest_published_plan(quiet_graph):
    from diagnostic_msgs.msg import DiagnosticArray

    from og_interfaces_msgs.action import Execute

    diagnostics = quiet_graph.subscribe('/diagnostics', DiagnosticArray)
    response = quiet_graph.client.plan('tlqg')
    assert response.success, response.message

    def tracker_has_plans():
        values = [{kv.key: kv.value for kv in st.values} for a in diagnostics
                  for st in a.status if st.name.startswith('tracker')]
        return values and int(values[-1].get('plans received', '0')) >= 1
    # The tracker learns plans from the transient-local topic: wait (bounded) until it has.
    assert quiet_graph.spin_until(tracker_has_plans, quiet_graph.client.timeout), \
        'the tracker reported no received plan in /diagnostics'
    quiet_graph.client.reset(seed=0)
    # What `ros2 action send_goal /execute og_interfaces_msgs/action/Execute "{}"` sends.
    result = quiet_graph.client.execute(Execute.Goal().plan)
    assert result.success, result.message
    planned = np.array([_cov(b) for b in response.trajectory.beliefs])
    executed = np.array([_cov(b) for b in result.executed_beliefs])
    assert np.max(np.abs(executed - planned)) <= 1e-9


def test_bad_request_then_good(quiet_graph):
    from og_interfaces_msgs.srv import Plan

    client = quiet_graph.client
    bad = Plan.Request(objective='tlqg')
    bad.problem.initial_covariance = [0.1, 0.0, 0.1]
    response = client._wait(client.plan_client.call_async(bad), 'bad plan')
    assert not response.success
    assert response.solver_status == 'invalid_request'
    assert 'initial_covariance' in response.message
    unknown = client.plan('foo')
    assert not unknown.success and 'objective' in unknown.message and 'foo' in unknown.message
    good = client.plan('tlqg')
    assert good.success, good.message
    assert all(p.running() for p in quiet_graph.procs), quiet_graph.logs()


def _scaled(problem, factor):
    """Scale Σx0, Σω and σν of the scenario (the small-noise regime of T-LQG)."""
    return replace(problem, initial_covariance=problem.initial_covariance * factor,
                   process_noise=problem.process_noise * factor,
                   measurement_noise=problem.measurement_noise * factor)


@pytest.mark.timeout(600)
def test_mean_nees_inside_chi_square_band(tmp_path, graph_timeouts):
    """50 seeded executions through the graph; mean NEES per step within the 99 % band.

    At the paper's full noise levels the EKF is not consistent (linearization error
    dominates; see the report): the check runs at 1 % of the paper's covariances.
    """
    from og_interfaces_msgs.msg import BeliefState

    runs = 50
    problem = _scaled(load_scenario(SCENARIO), 0.01)
    g = DemoGraph.for_problem(problem, tmp_path, **graph_timeouts)
    try:
        truth = g.subscribe('ground_truth_state', BeliefState)
        response = g.client.plan('tlqg')
        assert response.success, response.message
        k = len(response.trajectory.beliefs) - 1
        values = np.zeros((runs, k + 1))
        for i in range(runs):
            reset = g.client.reset(seed=1000 + i)
            del truth[:]
            result = g.client.execute(response.trajectory)
            # Every step executed (issue 12: a noisy run may fail its verdict, e.g. end
            # outside the goal ball; the NEES is measured on all of them).
            assert len(result.executed_beliefs) == k + 1, result.message
            deadline_ok = g.spin_until(lambda: set(range(1, k + 1)) <= {m.step for m in truth},
                                       g.client.timeout)
            assert deadline_ok, (f'run {i}: waited {g.client.timeout:g} s for the true states '
                                 f'of steps 1..{k}; got steps {[m.step for m in truth]}')
            by_step = {m.step: np.array(m.mean) for m in truth}
            by_step[0] = np.array(reset.state)
            for t, b in enumerate(result.executed_beliefs):
                values[i, t] = nees(by_step[t], np.array(b.mean), _cov(b))
        lo, hi = mean_nees_band(runs, 2, 0.99)
        mean = values.mean(axis=0)
        assert np.all((mean >= lo) & (mean <= hi)), (mean, (lo, hi))
    finally:
        g.close()



def test_goals_that_cannot_run_are_rejected(tmp_path, graph_timeouts):
    """Issue 9: goals that cannot run are rejected by the goal callback.

    An execute goal without any plan, and a plan whose observation model is not
    the robot's, are rejected by the goal callback (they used to be accepted and aborted,
    the mismatch after 2 s and 97 rejected measurements); a reset_robot state of 1e308 is
    refused (it used to be accepted, and the robot then published NaN).
    """
    from og_interfaces_msgs.action import Execute
    from og_interfaces_msgs.srv import ResetRobot

    g = DemoGraph.for_problem(load_scenario(SCENARIO), tmp_path,
                              sim={'simulate_noise': False, 'observation_model': 'range'},
                              **graph_timeouts)
    try:
        client = g.client
        assert client.robot_info.observation_model == 'range'
        empty = client._wait(client.execute_client.send_goal_async(Execute.Goal()), 'goal')
        assert not empty.accepted, 'an empty goal without any published plan must be rejected'
        response = client.plan('tlqg')
        assert response.success, response.message
        with pytest.raises(RuntimeError, match='rejected'):
            client.execute(response.trajectory)
        log = next(p for p in g.procs if p.name == 'tracker_node').output()
        assert "observation model 'range_squared' (robot: 'range')" in log, log[-2000:]
        assert 'no plan has been published' in log, log[-2000:]

        before = client.reset(seed=0).state
        bad = client._wait(client.reset_client.call_async(
            ResetRobot.Request(state=[1e308, 0.0], seed=-1)), 'reset_robot')
        assert not bad.success and 'state' in bad.message and 'workspace' in bad.message, \
            bad.message
        again = client.reset(seed=0).state
        assert list(again) == list(before)
        assert all(p.running() for p in g.procs), g.logs()
    finally:
        g.close()
