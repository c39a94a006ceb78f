"""Issue 12 across processes: the tracker's verdict, its plausibility screen and replanning.

The installed executables (``planner_node``, ``sim_robot_node``, ``tracker_node``, and
``recorder_node`` where a bag is checked) run on a leased ``ROS_DOMAIN_ID``
(:class:`og_planner.demo.graph.DemoGraph`); this process is the client (and, in the
impostor test, the impostor). Every wait is bounded; :meth:`DemoGraph.close` stops every
process even when a test fails.

- A diverging execution (a horizon-300 ``initial`` plan with noise) does not report
  success.
- An impostor racing the robot on ``range`` with range² values of 1e3: the tracker takes
  (almost) none of them, the estimate never jumps beyond 3 sigma of the predicted
  covariance, and the rejections are counted by kind in /diagnostics.
- Replanning every 2 steps raises the revision, keeps the plan id, publishes the replans on
  ``planned_trajectory`` (they land in the bag), and the execution with a noise-free robot
  equals the core's Monte Carlo run with replanning
  (:func:`~og_planner.core.evaluation.monte_carlo.simulate_run`, the same
  :class:`~og_planner.core.execution.replanning.ReplanningLoop` with
  :func:`~og_planner.core.execution.replanning.core_replanner`) to 1e-9.
"""
from __future__ import annotations

import threading

import numpy as np
import pytest

pytest.importorskip('og_interfaces_msgs.srv')

from og_planner.core.execution.run import ExecutionSettings
from og_planner.ros.conversions import trajectory_from_msg, trajectory_to_msg
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.evaluation.monte_carlo import simulate_run
from og_planner.core.models.problem import straight_line_controls
from og_planner.core.execution.replan_policy import ReplanPolicy
from og_planner.core.models.scenarios import load_scenario
from og_planner.demo.graph import DemoGraph, write_params_file
from og_planner.ros.processes import wait_until

SCENARIO = 'paper_range_squared'


def _goal_id_hex(handle) -> str:
    return bytes(handle.goal_id.uuid).hex()


def _execute(graph, trajectory, feedback=None):
    """Send an execute goal; return ``(goal handle, result)`` (bounded waits)."""
    from og_interfaces_msgs.action import Execute

    client = graph.client
    future = client.execute_client.send_goal_async(
        Execute.Goal(plan=trajectory),
        feedback_callback=(lambda fb: feedback.append(fb.feedback)) if feedback is not None
        else None)
    handle = client._wait(future, 'execute goal')
    assert handle.accepted, 'the tracker rejected the goal'
    wrapped = client._wait(handle.get_result_async(), 'execute result',
                           timeout=client.timeout + 0.5 * len(trajectory.beliefs))
    return handle, wrapped


def _events(graph):
    from og_interfaces_msgs.msg import ExecutionEvent
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return graph.subscribe('execution_events', ExecutionEvent,
                           QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))


def _wait_events(graph, events, execution_id, final, timeout=20.0):
    ok = graph.spin_until(lambda: any(e.execution_id == execution_id and e.event == final
                                      for e in events), timeout)
    assert ok, [(e.execution_id, e.event) for e in events]
    return [e for e in events if e.execution_id == execution_id]


def test_diverging_execution_does_not_report_success(tmp_path, graph_timeouts):
    """Issue 12: a horizon-300 ``initial`` plan with noise diverges; it must not succeed.

    On main this execution SUCCEEDED (the estimate hundreds of metres from the truth).
    """
    from action_msgs.msg import GoalStatus

    problem = load_scenario(SCENARIO).copy(horizon=300, initial_controls=None)
    problem = problem.copy(initial_controls=straight_line_controls(problem).tolist())
    res = evaluate(problem, problem.initial_guess())
    plan = trajectory_to_msg(problem, res.states, res.evolution.P_post, res.controls, 'initial',
                             plan_id='diverging-300')
    # gate_wait 0: no impostor here, so no second measurement of a step can arrive; the gated
    # one goes to the filter at once (the same predict-only step) instead of after 0.1 s of
    # waiting on each of the ~290 gated steps (29 s of this test's 37 s under load).
    with DemoGraph.for_problem(problem, tmp_path, sim={'simulate_noise': True, 'seed': 3},
                               timeout=graph_timeouts['timeout'],
                               tracker={**graph_timeouts['tracker'], 'gate_wait': 0.0}) as graph:
        events = _events(graph)
        graph.client.reset(seed=3)
        handle, wrapped = _execute(graph, plan)
        result = wrapped.result
        assert not result.success, result.message
        assert wrapped.status == GoalStatus.STATUS_ABORTED  # on_inconsistent: abort
        assert result.verdict_reasons, result.message
        assert 'verdict failed' in result.message
        mine = _wait_events(graph, events, _goal_id_hex(handle), 'failed')
        assert [e.event for e in mine] == ['started', 'failed']
        assert {e.plan_id for e in mine} == {'diverging-300'}
        assert result.execution_id == _goal_id_hex(handle)


class Impostor:
    """Races the robot: on every command it publishes range² values of 1e3 for its step.

    Its own node in the test's context, spun by its own executor thread; ``sent`` counts
    the bogus measurements, ``commands`` the first command of each step (the executed
    controls, to recompute the predictions).
    """

    VALUE = 1e3

    def __init__(self, context, ids, variance):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data

        from og_interfaces_msgs.msg import ControlCommand, RangeMeasurement
        from sim_robot.sim_robot_node import CMD_QOS

        self._Range = RangeMeasurement
        self.node = rclpy.create_node('impostor', context=context)
        self.pub = self.node.create_publisher(RangeMeasurement, 'range', qos_profile_sensor_data)
        self.node.create_subscription(ControlCommand, 'cmd', self._on_cmd, CMD_QOS)
        self.ids, self.variance = list(ids), float(variance)
        self.sent = 0
        self.per_step = {}
        self.commands = {}
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_cmd(self, msg):
        if msg.step >= 2**31:
            return
        self.commands.setdefault(int(msg.step), np.array(msg.values, dtype=float))
        self.pub.publish(self._Range(step=msg.step + 1, model='range_squared',
                                     landmark_ids=self.ids,
                                     values=[self.VALUE] * len(self.ids),
                                     variances=[self.variance] * len(self.ids)))
        self.sent += 1
        self.per_step[int(msg.step) + 1] = self.per_step.get(int(msg.step) + 1, 0) + 1

    def close(self):
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(timeout=2.0)
        self.node.destroy_node()


def _jumps_and_uses(problem, result, commands):
    """Measure each step's update and whether it used the bogus values.

    Returns the Mahalanobis size of each update under the predicted covariance, and the
    number of steps whose executed update equals the EKF update with the bogus values.
    """
    from og_planner.core.estimation.ekf import BeliefEKF

    motion, obs = problem.motion(), problem.observation()
    ids = list(problem.landmark_ids)
    bogus = np.full(len(ids), Impostor.VALUE)
    beliefs = result.executed_beliefs
    n = motion.n_x
    jumps, used = [], 0
    for t in range(len(beliefs) - 1):
        x, P = np.array(beliefs[t].mean), np.reshape(beliefs[t].covariance, (n, n))
        ekf = BeliefEKF(motion, obs, x, P, problem.process_noise, None)
        ekf.predict(commands[t])
        x_pred, P_pred = ekf.x, ekf.P
        ekf.update(bogus)
        x_next = np.array(beliefs[t + 1].mean)
        if np.max(np.abs(ekf.x - x_next)) <= 1e-6:
            used += 1
        d = x_next - x_pred
        jumps.append(float(np.sqrt(d @ np.linalg.solve(P_pred, d))))
    return jumps, used


def test_impostor_values_are_rejected_and_counted(tmp_path, graph_timeouts):
    """Issue 12 target: >= 99 % of the bogus values rejected, no jump beyond 3 sigma.

    On main, 15 of 15 seven-step executions with such an impostor jumped by more than 5 m.
    """
    from action_msgs.msg import GoalStatus

    problem = load_scenario(SCENARIO)
    runs, steps = 15, int(problem.horizon)
    # The robot's process noise (0.3 m^2 per step) leaves the final estimate about 0.5 m
    # from the goal of radius 0.1 m: the verdict fails on the goal ball whatever the
    # impostor does ("fail": the goal still succeeds, with the reasons).
    tracker = {**graph_timeouts['tracker'], 'on_inconsistent': 'fail'}
    with DemoGraph.for_problem(problem, tmp_path, sim={'simulate_noise': True},
                               timeout=graph_timeouts['timeout'], tracker=tracker) as graph:
        plan = graph.client.plan('tlqg')
        assert plan.success, plan.message
        impostor = Impostor(graph.context, problem.landmark_ids,
                            problem.measurement_noise)
        try:
            wait_until(lambda: impostor.pub.get_subscription_count() >= 1
                       and impostor.node.count_publishers('cmd') >= 1, 30.0,
                       what='the impostor matched with the tracker')
            all_jumps, used, sent, last_step, gated_steps = [], 0, 0, 0, 0
            for seed in range(runs):
                impostor.commands.clear()
                impostor.per_step.clear()
                before = impostor.sent
                graph.client.reset(seed=seed)
                _handle, wrapped = _execute(graph, plan.trajectory)
                result = wrapped.result
                assert len(result.executed_beliefs) == steps + 1, result.message
                assert wrapped.status == GoalStatus.STATUS_SUCCEEDED, result.message
                assert not any('gated' in r or 'NIS' in r for r in result.verdict_reasons), \
                    result.verdict_reasons
                # The impostor's own subscription may lag behind the tracker on a loaded
                # machine: wait until it has seen the command of every step.
                wait_until(lambda: len(impostor.commands) >= steps, 30.0,
                           what='the impostor seeing every command of the execution')
                jumps, n_used = _jumps_and_uses(problem, result, impostor.commands)
                all_jumps += jumps
                used += n_used
                sent += impostor.sent - before
                # Those answering the last command may arrive after the execution ended.
                last_step += impostor.per_step.get(steps, 0)
                gated_steps += result.gated_steps

            # The tracker's /diagnostics count them by kind (totals over the runs); a
            # bogus value taken because no plausible one came within gate_wait is gated
            # by the filter (a predict-only step, result.gated_steps).
            def counted():
                s = graph.client.tracker_status
                return sum(int(s.get(f'rejected: {k} (total)', '0'))
                           for k in ('gated', 'late', 'old step'))
            # ``range`` is best effort (sensor data QoS, depth 5): on a loaded machine some
            # bogus values never reach the tracker (a stress run lost 8 of 90), so at least
            # 80 % of those sent must be counted, not all.
            assert graph.spin_until(
                lambda: counted() + gated_steps >= 0.8 * (sent - used - last_step), 10.0), \
                (counted(), gated_steps, sent, used, last_step, graph.client.tracker_status)
            graph_status = dict(graph.client.tracker_status)
            n_counted = counted()
        finally:
            impostor.close()
    rejected_fraction = 1.0 - used / sent
    print(f'\nimpostor: {sent} bogus measurements, {used} used, rejected '
          f'{100 * rejected_fraction:.2f} %; largest update {max(all_jumps):.3g} sigma of '
          f'the predicted covariance; counted {n_counted} (by kind: '
          f'{ {k: v for k, v in graph_status.items() if k.startswith("rejected: ")} }), '
          f'{gated_steps} gated steps')
    assert sent >= runs * steps
    assert rejected_fraction >= 0.99
    assert max(all_jumps) <= 3.0, sorted(all_jumps)[-5:]


def test_replans_raise_the_revision_land_in_the_bag_and_equal_the_core(tmp_path,
                                                                      graph_timeouts):
    """Replan every 2 steps through the plan service; compare with the core.

    Revision 2 at the end (replans at steps 2 and 4; none at 6, one step left), the replans
    published and recorded, the noise-free execution equal to the core's replanning loop
    to 1e-9.
    """
    from rosbags.highlevel import AnyReader

    problem = load_scenario(SCENARIO)
    bag = tmp_path / 'bag'
    params = write_params_file(problem, tmp_path / 'params.yaml', {
        'sim_robot': {'mode': 'lockstep', 'simulate_noise': False},
        'tracker': {**graph_timeouts['tracker'], 'reset_robot_on_execute': True,
                    'replan_mode': 'every', 'replan_period': 2, 'replan_timeout': 60.0,
                    # every replan followed: noise-free, each is predicted no better than
                    # continuing and would be rejected by the default 'better' (issue 22)
                    'replan_accept': 'always'}})
    graph = DemoGraph(params, tmp_path, timeout=graph_timeouts['timeout'], record=bag)
    try:
        events = _events(graph)
        response = graph.client.plan('tlqg')
        assert response.success, response.message
        plan_id = response.trajectory.plan_id
        assert plan_id and response.trajectory.revision == 0
        feedback = []
        handle, wrapped = _execute(graph, response.trajectory, feedback)
        result = wrapped.result
        assert result.success, result.message
        assert (result.plan_id, result.revision, result.replans,
                result.replan_failures) == (plan_id, 2, 2, 0)
        mine = _wait_events(graph, events, _goal_id_hex(handle), 'succeeded')
        assert [(e.event, e.revision, e.step) for e in mine] == [
            ('started', 0, 0), ('replanned', 1, 2), ('replanned', 2, 4),
            ('succeeded', 2, 7)]
        assert {e.plan_id for e in mine} == {plan_id}
        # rclpy drops feedback that arrives after the result (the events above are the
        # complete record); the feedback that arrived agrees with them.
        graph.spin_until(lambda: len(feedback) >= 7, 2.0)
        assert feedback, 'no feedback at all'
        for f in feedback:
            assert f.plan_id == plan_id and f.revision == (0 if f.step < 2 else
                                                           1 if f.step < 4 else 2), f
            assert f.event == ('replanned' if f.step in (2, 4) else ''), f
        # The core test: the Monte Carlo with replanning (one noise-free run)
        # equals the tracker's noise-free execution.
        _, states, covs, controls = trajectory_from_msg(response.trajectory)
        core = simulate_run(problem, states, controls, covs,
                            ExecutionSettings(objective='tlqg',
                                              replan=ReplanPolicy(mode='every', period=2,
                                                                  accept='always')), seed=0,
                            simulate_noise=False)
        got_means = np.array([b.mean for b in result.executed_beliefs])
        got_cov = np.array([np.reshape(b.covariance, (2, 2)) for b in result.executed_beliefs])
        assert np.max(np.abs(got_means - core.estimates)) <= 1e-9
        assert np.max(np.abs(got_cov - core.covariances)) <= 1e-9
        assert core.revision == 2 and [(e.step, e.ok) for e in core.events] == [
            (2, True), (4, True)]
        assert graph.finish_recording('{}') == 0
    finally:
        graph.close()
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == '/planned_trajectory']
        plans = [reader.deserialize(raw, c.msgtype)
                 for c, _t, raw in reader.messages(connections=conns)]
    got = sorted((p.plan_id, p.revision, p.start_step, len(p.controls) // 2) for p in plans)
    assert got == [(plan_id, 0, 0, 7), (plan_id, 1, 2, 5), (plan_id, 2, 4, 3)], got
    # The last replan starts at the estimate of step 4 and ends at the goal.
    replan2 = [p for p in plans if p.revision == 2][0]
    _, states, _, _ = trajectory_from_msg(replan2)
    np.testing.assert_allclose(states[0], core.estimates[4], atol=1e-9)


def _tampered(trajectory, change):
    import copy

    msg = copy.deepcopy(trajectory)
    change(msg)
    return msg


def _move_landmarks(msg):
    for lm in msg.problem.landmarks:
        lm.position.x += 3.0


def _negate_covariances(msg):
    for b in msg.beliefs[1:]:
        b.covariance = [-v for v in b.covariance]


def test_plans_that_do_not_fit_the_robot_are_refused_and_so_are_bad_commands(
        tmp_path, graph_timeouts):
    """Issue 19: executions check what they execute; the robot what it is told to do.

    On main each of these plans was accepted and SUCCEEDED (landmarks moved by 3 m: the
    estimate 2.99 m off, mean NEES 2757), and the robot applied a command of 1e300 (its
    ranges NaN). Now each goal is rejected in the goal callback, the tracker's
    /diagnostics name the check, and nothing is commanded; the robot refuses the command
    (counted in its /diagnostics) and stays where it is; the untampered plan then runs.
    """
    import time

    from diagnostic_msgs.msg import DiagnosticArray
    from og_interfaces_msgs.action import Execute
    from og_interfaces_msgs.msg import ControlCommand
    from sim_robot.sim_robot_node import CMD_QOS

    problem = load_scenario(SCENARIO)
    with DemoGraph.for_problem(problem, tmp_path, sim={'simulate_noise': False},
                               **graph_timeouts) as graph:
        client = graph.client
        diagnostics = graph.subscribe('/diagnostics', DiagnosticArray)

        def status(prefix):
            for arr in reversed(diagnostics):
                for s in arr.status:
                    if s.name.startswith(prefix):
                        return {kv.key: kv.value for kv in s.values}
            return {}

        plan = client.plan('tlqg')
        assert plan.success, plan.message
        cases = [
            (_move_landmarks, 'landmark positions: 3 of 3 differ'),
            (_negate_covariances, 'not positive semi-definite'),
            (lambda m: setattr(m.problem, 'goal_radius', 1e6), 'beyond the workspace'),
            (lambda m: setattr(m.problem, 'goal_radius', 5e-324),
             'goal_radius = 4.94066e-324: must be >= 1e-09'),
            (lambda m: setattr(m.problem, 'measurement_noise', 0.2), 'measurement_noise'),
            (lambda m: setattr(m.problem, 'process_noise', [0.3, 0.0, 0.0, 0.2]),
             'process_noise'),
            (lambda m: m.beliefs[0].mean.__setitem__(0, -1.4), 'prior mean'),
        ]
        for i, (change, fragment) in enumerate(cases):
            start = time.monotonic()
            handle = client._wait(client.execute_client.send_goal_async(
                Execute.Goal(plan=_tampered(plan.trajectory, change))), 'execute goal')
            refused_in = time.monotonic() - start
            assert not handle.accepted, fragment
            assert graph.spin_until(lambda: status('tracker').get('rejected goals') == str(
                i + 1), 10.0), (fragment, status('tracker'))
            assert fragment in status('tracker')['last rejected goal'], status('tracker')
            print(f'\nrefused in {1e3 * refused_in:.1f} ms: '
                  f'{status("tracker")["last rejected goal"][:160]}')
        # The robot refuses a command of 1e300 for its current step and does not move.
        pub = client.node.create_publisher(ControlCommand, 'cmd', CMD_QOS)
        wait_until(lambda: pub.get_subscription_count() >= 1, 30.0, what='cmd matched')
        client.reset(seed=0)
        pub.publish(ControlCommand(step=0, values=[1e300, 0.0]))
        assert graph.spin_until(
            lambda: status('sim_robot').get('commands_over_bound') == '1', 10.0), \
            status('sim_robot')
        robot = status('sim_robot')
        assert robot['step'] == '0' and 'control_bound = 0.8' in robot['last refusal']
        # ... and the plan as planned runs from there.
        result = client.execute(plan.trajectory)
        assert result.success, result.message
        assert all(p.running() for p in graph.procs), graph.logs()
