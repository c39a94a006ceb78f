"""og-report on bags with plan identity: every execution, matched to its plan by id.

The bags are written here with :class:`og_planner.bag.writer.BagWriter` the way the recorder
leaves them: plans (``planned_trajectory``, with ``plan_id`` / ``revision`` /
``start_step``), the tracker's ``execution_events`` (``started`` … final event), its
``executed_belief`` stream and the robot's ``ground_truth_state``, every message stamped
with the publisher's clock. og-report must report every execution with its plan id and
outcome (two executions of one plan; executions of two plans interleaved in time; an
execution with two replans, compared step by step with the revision in force; a replan
message delivered twice; a crashed execution without final event) and keep the order rule
for bags without events (test_report_old_bag.py holds a bag of an older version).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import pytest

from og_planner.core.evaluation.monte_carlo import simulate_run
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.models.scenarios import load_scenario
from og_planner.report.records import ReportError
from og_planner.report.cli import main
from og_planner.report.run_info import make_run_info, parse_run_info
from og_planner.report.figures import plot_planned_vs_executed

pytest.importorskip('og_interfaces_msgs.msg')
serialization = pytest.importorskip('rclpy.serialization')

from builtin_interfaces.msg import Time  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from og_interfaces_msgs.action import Execute  # noqa: E402
from og_interfaces_msgs.msg import ExecutionEvent  # noqa: E402

from og_planner.bag.writer import BagWriter  # noqa: E402
from og_planner.bag.qos import qos_profile  # noqa: E402
from og_planner.ros.conversions import belief_to_msg, trajectory_to_msg  # noqa: E402
from wire import wire_bytes  # noqa: E402

T0 = 1_700_000_000_000_000_000
MS = 1_000_000
RUNS = '2'
EXEC_A, EXEC_B, EXEC_C = 'a1' * 16, 'b2' * 16, 'c3' * 16


def _time(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


@dataclasses.dataclass
class Plan:
    label: str
    plan_id: str
    states: np.ndarray
    covariances: np.ndarray
    controls: np.ndarray


class Script:
    """Messages of a run in time order, written as a recorder would (receive = stamp + 1 µs)."""

    TOPICS = {
        '/planned_trajectory': ('og_interfaces_msgs/msg/BeliefTrajectory',
                                qos_profile('reliable', 'transient_local')),
        '/executed_belief': ('og_interfaces_msgs/msg/BeliefState', qos_profile('reliable')),
        '/ground_truth_state': ('og_interfaces_msgs/msg/BeliefState', qos_profile('reliable')),
        '/execution_events': ('og_interfaces_msgs/msg/ExecutionEvent', qos_profile('reliable')),
        '/execute/_action/feedback': ('og_interfaces_msgs/action/Execute_FeedbackMessage',
                                      qos_profile('reliable')),
        '/run_info': ('std_msgs/msg/String', qos_profile('reliable', 'transient_local')),
    }

    def __init__(self) -> None:
        self.problem = load_scenario('paper_range_squared').validate()
        self.now = T0
        self.messages: List[Tuple[str, int, object]] = []

    def tick(self) -> int:
        self.now += MS
        return self.now

    def add(self, topic: str, msg, receive: Optional[int] = None) -> None:
        self.messages.append((topic, receive if receive is not None else self.now + 1000, msg))

    def plan(self, label: str, plan_id: str, objective: str = 'initial',
             bend: float = 0.0) -> Plan:
        U = self.problem.initial_guess().copy()
        U[:3, 0] += bend
        U[4:, 0] -= bend
        ev = evaluate(self.problem, U)
        p = Plan(label, plan_id, ev.states, ev.evolution.P_post, ev.controls)
        self.add('/planned_trajectory', trajectory_to_msg(
            self.problem, p.states, p.covariances, p.controls, objective, stamp=_time(self.tick()),
            plan_id=plan_id))
        return p

    def event(self, execution_id: str, plan_id: str, event: str, step: int = 0,
              revision: int = 0, message: str = '') -> ExecutionEvent:
        msg = ExecutionEvent(execution_id=execution_id, plan_id=plan_id, revision=revision,
                             step=step, event=event, message=message)
        msg.header.stamp = _time(self.tick())
        msg.header.frame_id = 'map'
        self.add('/execution_events', msg)
        return msg

    def execute(self, execution_id: str, plan: Plan, seed: int, final: Optional[str] = 'succeeded',
                steps: Optional[int] = None, replans: Sequence[Tuple[int, str]] = (),
                message: str = '', feedback: bool = False,
                prior_first: bool = False) -> Dict[str, object]:
        """Events, beliefs and truths of one execution; replans at the given (step, reason).

        ``prior_first``: the step-0 belief is stamped before the ``started`` event.
        """
        run = simulate_run(self.problem, plan.states, plan.controls, plan.covariances, seed=seed)
        K = len(plan.controls) if steps is None else steps
        n = plan.states.shape[1]
        if prior_first:
            self.add('/executed_belief', belief_to_msg(run.estimates[0], run.covariances[0], 0,
                                                       _time(self.tick())))
        self.event(execution_id, plan.plan_id, 'started')
        truth = belief_to_msg(run.true_states[0], np.zeros((n, n)), 0, _time(self.tick()))
        self.add('/ground_truth_state', truth)
        revisions = {}
        for t in range(K + 1):
            if t:
                self.add('/ground_truth_state', belief_to_msg(
                    run.true_states[t], np.zeros((n, n)), t, _time(self.tick())))
            belief = belief_to_msg(run.estimates[t], run.covariances[t], t, _time(self.tick()))
            if prior_first and not t:
                pass
            elif feedback:
                if t:
                    fb = Execute.Impl.FeedbackMessage()
                    fb.goal_id.uuid = list(bytes.fromhex(execution_id))
                    fb.feedback = Execute.Feedback(step=t, estimate=belief)
                    self.add('/execute/_action/feedback', fb)
            else:
                self.add('/executed_belief', belief)
            for step, reason in replans:
                if step == t:
                    revision = len(revisions) + 1
                    revisions[revision] = self.replan(plan, revision, step, run.estimates[t],
                                                      run.covariances[t])
                    self.event(execution_id, plan.plan_id, 'replanned', step, revision, reason)
        if final is not None:
            self.event(execution_id, plan.plan_id, final, K, len(revisions), message)
        return {'run': run, 'steps': K, 'revisions': revisions}

    def replan(self, plan: Plan, revision: int, step: int, mean, cov) -> np.ndarray:
        """Publish the replan of ``plan`` from the belief at ``step``; return its P⁺."""
        problem = dataclasses.replace(self.problem, start_mean=np.asarray(mean),
                                      initial_covariance=np.asarray(cov),
                                      horizon=len(plan.controls) - step,
                                      initial_controls=plan.controls[step:]).validate()
        ev = evaluate(problem, plan.controls[step:])
        msg = trajectory_to_msg(problem, ev.states, ev.evolution.P_post, ev.controls, 'initial',
                                stamp=_time(self.tick()), plan_id=plan.plan_id,
                                revision=revision, start_step=step)
        self.add('/planned_trajectory', msg)
        self.last_replan = msg
        return ev.evolution.P_post

    def write(self, path: Path, topics: Optional[Sequence[str]] = None) -> Path:
        with BagWriter(path) as writer:
            for topic, (msgtype, qos) in self.TOPICS.items():
                if topics is None or topic in topics:
                    writer.add_topic(topic, msgtype, [qos])
            for topic, receive, msg in sorted(self.messages, key=lambda m: m[1]):
                if topics is None or topic in topics:
                    writer.write(topic, receive, wire_bytes(msg))
        return path


def _report(script: Script, tmp_path: Path, capsys, **kwargs) -> Tuple[dict, str]:
    bag = script.write(tmp_path / 'bag', **kwargs)
    out = tmp_path / 'report'
    assert main([str(bag), '-o', str(out), '--runs', RUNS, '--no-progress']) == 0
    capsys.readouterr()
    return (json.loads((out / 'summary.json').read_text()),
            (out / 'report.md').read_text())


def _traces(covariances) -> List[float]:
    return [float(np.trace(c)) for c in covariances]


def _line(summary: dict, gid: str):
    fig = plot_planned_vs_executed(summary)
    lines = [ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid() == gid]
    assert len(lines) == 1, gid
    return lines[0]


def test_two_executions_of_one_plan_are_both_reported(tmp_path, capsys):
    s = Script()
    plan = s.plan('initial', 'plan-one')
    first = s.execute(EXEC_A, plan, seed=1)
    second = s.execute(EXEC_B, plan, seed=2, final='aborted', steps=4,
                       message='no valid measurement for step 5 within 2 s')
    summary, md = _report(s, tmp_path, capsys)
    assert summary['version'] == 4 and len(summary['plans']) == 1
    got = [(e['execution_id'], e['plan'], e['plan_id'], e['matched'], e['outcome'], e['steps'])
           for e in summary['executions']]
    assert got == [(EXEC_A, 'initial', 'plan-one', 'identity', 'succeeded', 7),
                   (EXEC_B, 'initial', 'plan-one', 'identity', 'aborted', 4)]
    for e, ex in zip(summary['executions'], (first, second)):
        run, k = ex['run'], ex['steps']
        np.testing.assert_array_equal(e['means'], run.estimates[:k + 1])
        np.testing.assert_array_equal(e['truth'], run.true_states[:k + 1])
        assert e['planned_trace'] == pytest.approx(_traces(plan.covariances[:k + 1]), abs=0)
        assert e['revisions_followed'] == [0] and e['replans'] == []
    assert summary['executions'][1]['message'] == 'no valid measurement for step 5 within 2 s'
    assert any('stopped after 4 of 7' in n for n in summary['executions'][1]['notes'])
    # The plan's own execution (the plan table) is its first one.
    np.testing.assert_array_equal(summary['plans'][0]['executed']['means'],
                                  first['run'].estimates)
    assert summary['notes'] == [
        'no run_info record in the bag: scenario from the problem, seeds, Monte-Carlo '
        'runs and LQR weights are defaults, solver statistics unknown']
    # The figure shows the later execution too (the first is the plan's own).
    later = _line(summary, 'executed:initial:1')
    assert list(later.get_ydata()) == pytest.approx(_traces(second['run'].covariances[:5]))
    assert '## Executions' in md and '2 executions recorded' in md
    for needle in (f'`{EXEC_A[:8]}`', '`plan-one`', '| succeeded | 7 |', '| aborted | 4 |',
                   f'Execution 1 (`{EXEC_B}`): aborted: no valid measurement'):
        assert needle in md, needle


def test_executions_of_two_plans_interleaved_in_time(tmp_path, capsys):
    s = Script()
    a = s.plan('initial', 'plan-a')
    b = s.plan('og', 'plan-b', objective='og', bend=0.25)
    runs = [s.execute(EXEC_A, b, seed=3), s.execute(EXEC_B, a, seed=4, prior_first=True),
            s.execute(EXEC_C, b, seed=5, final='canceled', steps=2)]
    summary, md = _report(s, tmp_path, capsys)
    assert [p['label'] for p in summary['plans']] == ['initial', 'og']
    assert [(e['plan'], e['plan_id'], e['outcome']) for e in summary['executions']] == [
        ('og', 'plan-b', 'succeeded'), ('initial', 'plan-a', 'succeeded'),
        ('og', 'plan-b', 'canceled')]
    for e, ex, plan in zip(summary['executions'], runs, (b, a, b)):
        np.testing.assert_array_equal(e['means'], ex['run'].estimates[:ex['steps'] + 1])
        assert e['planned_trace'] == pytest.approx(
            _traces(plan.covariances[:ex['steps'] + 1]), abs=0)
        assert not any('prior differs' in n for n in e['notes'])
    # Each plan's executed beliefs are its own first execution (not the one in order).
    np.testing.assert_array_equal(summary['plans'][0]['executed']['means'],
                                  runs[1]['run'].estimates)
    np.testing.assert_array_equal(summary['plans'][1]['executed']['means'],
                                  runs[0]['run'].estimates)
    assert not any('prior differs' in n for p in summary['plans'] for n in p['notes'])
    assert '| canceled | 2 |' in md


def test_an_execution_with_two_replans_follows_the_revision_in_force(tmp_path, capsys):
    s = Script()
    plan = s.plan('initial', 'plan-r')
    ex = s.execute(EXEC_A, plan, seed=6, replans=[(2, 'NIS window outside its band'),
                                                  (5, 'every 3 steps')])
    summary, md = _report(s, tmp_path, capsys)
    assert [p['label'] for p in summary['plans']] == ['initial']  # replans are no plans
    (e,) = summary['executions']
    assert e['outcome'] == 'succeeded' and e['revisions_followed'] == [0, 1, 2]
    assert [(r['revision'], r['start_step'], r['recorded']) for r in e['revisions']] == [
        (0, 0, True), (1, 2, True), (2, 5, True)]
    assert e['replans'] == [
        {'step': 2, 'revision': 1, 'ok': True, 'reason': 'NIS window outside its band'},
        {'step': 5, 'revision': 2, 'ok': True, 'reason': 'every 3 steps'}]
    assert e['revision_in_force'] == [0, 0, 1, 1, 1, 2, 2, 2]
    p1, p2 = ex['revisions'][1], ex['revisions'][2]
    expected = (_traces(plan.covariances[:2]) + _traces(p1[:3]) + _traces(p2[:3]))
    assert e['planned_trace'] == pytest.approx(expected, abs=0)
    assert e['sum_planned_trace'] == pytest.approx(sum(expected[1:]), rel=1e-12)
    assert e['sum_executed_trace'] == pytest.approx(
        sum(_traces(ex['run'].covariances[1:])), rel=1e-12)
    assert expected != pytest.approx(_traces(plan.covariances))  # the replans matter
    assert 'step 2 → revision 1 (NIS window outside its band); step 5 → revision 2' in md
    assert '| 5 | 2 |' in md  # the per-step table: revision 2 in force from step 5
    in_force = _line(summary, 'in_force:initial:0')
    assert list(in_force.get_ydata()) == pytest.approx(expected, abs=0)


def test_a_replan_delivered_twice_and_a_failed_replan(tmp_path, capsys):
    s = Script()
    plan = s.plan('initial', 'plan-d')
    s.event(EXEC_A, 'plan-d', 'started')
    n = plan.states.shape[1]
    run = simulate_run(s.problem, plan.states, plan.controls, plan.covariances, seed=8)
    for t in range(len(plan.controls) + 1):
        s.add('/executed_belief', belief_to_msg(run.estimates[t], run.covariances[t], t,
                                                _time(s.tick())))
        if t == 3:
            s.replan(plan, 1, 3, run.estimates[t], run.covariances[t])
            s.event(EXEC_A, 'plan-d', 'replanned', 3, 1, 'deviation 3.2 sigma')
            # A latched re-match: the same replan again, later, and the same event again.
            s.add('/planned_trajectory', s.last_replan, receive=s.tick())
            s.add('/execution_events', s.messages[-2][2], receive=s.tick())
        if t == 4:
            # The tracker names the revision it continues on (the one in force).
            s.event(EXEC_A, 'plan-d', 'replan_failed', 4, 1, 'planner did not answer')
    s.event(EXEC_A, 'plan-d', 'succeeded', 7, 1)
    assert n == 2
    summary, md = _report(s, tmp_path, capsys)
    assert len(summary['plans']) == 1
    (e,) = summary['executions']
    assert [(r['revision'], r['start_step']) for r in e['revisions']] == [(0, 0), (1, 3)]
    assert e['replans'] == [
        {'step': 3, 'revision': 1, 'ok': True, 'reason': 'deviation 3.2 sigma'},
        {'step': 4, 'revision': 1, 'ok': False, 'reason': 'planner did not answer'}]
    assert e['revisions_followed'] == [0, 1] and e['notes'] == []
    assert 'step 4: failed, on revision 1 (planner did not answer)' in md


def test_an_execution_without_final_event_is_unfinished(tmp_path, capsys):
    """A crashed execution ends where the next starts; its successor keeps its own prior."""
    s = Script()
    plan = s.plan('initial', 'plan-u')
    crashed = s.execute(EXEC_A, plan, seed=9, final=None, steps=3)
    after = s.execute(EXEC_B, plan, seed=10, prior_first=True)  # prior before "started"
    summary, md = _report(s, tmp_path, capsys)
    assert [(e['execution_id'], e['outcome'], e['steps']) for e in summary['executions']] == [
        (EXEC_A, 'unfinished', 3), (EXEC_B, 'succeeded', 7)]
    np.testing.assert_array_equal(summary['executions'][0]['means'],
                                  crashed['run'].estimates[:4])
    np.testing.assert_array_equal(summary['executions'][1]['means'], after['run'].estimates)
    assert any('no final event' in n for n in summary['executions'][0]['notes'])
    assert '| unfinished | 3 |' in md


def test_feedback_is_matched_by_goal_id(tmp_path, capsys):
    """Without executed_belief the action feedback's goal id names the execution."""
    s = Script()
    plan = s.plan('initial', 'plan-f')
    runs = [s.execute(EXEC_B, plan, seed=11, feedback=True),
            s.execute(EXEC_A, plan, seed=12, feedback=True, final='failed', steps=5)]
    summary, _ = _report(s, tmp_path, capsys)
    assert [(e['execution_id'], e['outcome'], e['steps']) for e in summary['executions']] == [
        (EXEC_B, 'succeeded', 7), (EXEC_A, 'failed', 5)]
    for e, ex in zip(summary['executions'], runs):
        k = ex['steps']
        np.testing.assert_array_equal(e['means'][1:], ex['run'].estimates[1:k + 1])
        np.testing.assert_array_equal(e['means'][0], plan.states[0])  # the plan's prior
        assert 'feedback' in e['source']


def test_a_bag_without_events_is_matched_by_order(tmp_path, capsys):
    """Plan ids but no execution_events (a tracker before them): the order rule, said so."""
    s = Script()
    a = s.plan('initial', 'plan-a')
    b = s.plan('og', 'plan-b', objective='og', bend=0.25)
    runs = [s.execute(EXEC_A, a, seed=13), s.execute(EXEC_B, b, seed=14)]
    summary, md = _report(s, tmp_path, capsys, topics=[
        '/planned_trajectory', '/executed_belief', '/ground_truth_state'])
    assert [(e['plan'], e['matched'], e['outcome'], e['execution_id'])
            for e in summary['executions']] == [('initial', 'order', 'unknown', ''),
                                                ('og', 'order', 'unknown', '')]
    for p, ex in zip(summary['plans'], runs):
        np.testing.assert_array_equal(p['executed']['means'], ex['run'].estimates)
    assert 'no execution_events recorded: executions matched to plans in order' in \
        summary['notes']
    assert '## Executions' not in md


def test_run_info_entries_are_matched_to_plans_by_plan_id(tmp_path, capsys):
    """og-demo's run_info names each plan's id: its statistics go to that plan, any order."""
    s = Script()
    a = s.plan('initial', 'plan-a')
    b = s.plan('og', 'plan-b', objective='og', bend=0.25)
    s.execute(EXEC_A, b, seed=15)
    s.add('/run_info', String(data=make_run_info('paper_range_squared', [
        {'label': 'og', 'objective': 'og', 'status': 'converged', 'plan_id': 'plan-b',
         'executed': True},
        {'label': 'initial', 'objective': 'initial', 'status': 'evaluated',
         'plan_id': 'plan-a', 'executed': False},
        {'label': 'tlqg', 'objective': 'tlqg', 'status': 'converged', 'plan_id': 'plan-c',
         'executed': False}], execution_seed=15, monte_carlo_runs=2)), receive=s.tick())
    summary, _ = _report(s, tmp_path, capsys)
    assert [(p['label'], p['status']) for p in summary['plans']] == [
        ('initial', 'evaluated'), ('og', 'converged')]
    assert summary['notes'] == []  # three entries for two plans: matched by id, no note
    assert [(e['plan'], e['plan_id']) for e in summary['executions']] == [('og', 'plan-b')]
    assert a.plan_id == 'plan-a'
    with pytest.raises(ReportError, match=r'plans\[1\]\.plan_id = 7 is not a string'):
        parse_run_info(json.dumps({'plans': [{}, {'plan_id': 7}]}))
    with pytest.raises(ReportError, match=r'plans\[0\] = 3 is not an object'):
        parse_run_info(json.dumps({'plans': [3]}))
