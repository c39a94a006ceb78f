"""The components of a belief in ``BeliefState`` (issue 22): conversion, records, wire format.

A Gaussian sum's components (weights, means, covariances, heaviest first) and its ambiguity
flag go into ``BeliefState.components`` / ``ambiguous`` and come back bit for bit (float64);
one Gaussian (EKF) and particles (PF) give none; a malformed component is refused naming the
field; a message decoded with the definition of a bag recorded before issue 22 (no such
fields) gives none. The wire format: Fast-CDR's bytes as a raw subscription records them
(``wire.wire_bytes``) decoded by rosbags' reader give every field back, with empty and
non-empty ``components`` in any position of a ``BeliefTrajectory`` and in the action
feedback (the padding lesson of issue 18's ``Obstacle``). No ROS graph: the tracker's
publication across processes is in tests/test_graph_cross_process.py, the recorder's bag
in tests/test_recorder_cross_process.py.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip('og_interfaces_msgs.msg')
pytest.importorskip('rclpy.serialization')

from og_interfaces_msgs.action import Execute
from og_interfaces_msgs.msg import BeliefComponent, BeliefState
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from og_planner.bag.contents import read_bag
from og_planner.bag.interfaces import project_typestore
from og_planner.bag.qos import qos_profile
from og_planner.bag.writer import BagWriter
from og_planner.core.estimation.beliefs import make_belief
from og_planner.core.estimation.ekf import BeliefEKF
from og_planner.core.execution.record import StepRecord, belief_components
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.scenarios import load_scenario
from og_planner.report.bag_read import _beliefs, _stamped
from og_planner.ros.conversions import belief_to_msg, components_from_msg, trajectory_to_msg
from og_planner.tracker.goals import step_belief
from wire import wire_bytes


def _execution(filter_name: str, steps: int = 4):
    """Return the tracker's belief of one run (seed 0) on ``paper_range``, off the plan.

    The truth starts 0.3 / -0.25 m off the prior mean (as in the cross-process test), so
    the Gaussian sum splits. Returns the belief and the last update's outcome.
    """
    problem = load_scenario('paper_range')
    motion, obs = problem.motion(), problem.observation()
    ekf = BeliefEKF.from_batch(make_belief(motion, obs, problem.start_mean,
                                           problem.initial_covariance, problem.process_noise,
                                           filter=filter_name, seeds=[0]))
    truth = problem.start_mean + np.array([0.3, -0.25])
    outcome = None
    for u in problem.initial_guess()[:steps]:
        truth = motion.f(truth, u)
        outcome = ekf.step_with(u, obs.h(truth))
    return ekf, outcome


def test_gaussian_sum_components_round_trip_exactly_through_the_message():
    ekf, outcome = _execution('gsf')
    w, m, P = belief_components(ekf)
    assert w.size >= 2, w  # split: a mixture, not one Gaussian
    assert np.all(np.diff(w) <= 0) and abs(w.sum() - 1.0) < 1e-12  # heaviest first
    np.testing.assert_array_equal(w, ekf.batch.components(0)[0])
    step = StepRecord(4, ekf.x, ekf.P, outcome=outcome, components=(w, m, P),
                      time_ns=1_500_000_000)
    msg = step_belief(step, 'map')
    assert len(msg.components) == w.size and msg.ambiguous == bool(outcome.ambiguous)
    assert isinstance(msg.components[0], BeliefComponent)
    got_w, got_m, got_P = components_from_msg(msg)
    assert got_w.tolist() == w.tolist()  # float64 on the wire: bit for bit
    assert got_m.tolist() == m.tolist() and got_P.tolist() == P.tolist()
    assert list(msg.mean) == ekf.x.tolist() and (msg.header.stamp.sec, msg.step) == (1, 4)


def test_the_ambiguity_flag_is_the_updates():
    for flag in (False, True):
        outcome = SimpleNamespace(ambiguous=flag, gated=False)
        step = StepRecord(1, np.zeros(2), np.eye(2), outcome=outcome)
        assert step_belief(step, 'map').ambiguous is flag
    assert step_belief(StepRecord(0, np.zeros(2), np.eye(2)), 'map').ambiguous is False


@pytest.mark.parametrize('filter_name', ['ekf', 'pf'])
def test_one_gaussian_and_particles_publish_no_components(filter_name):
    ekf, outcome = _execution(filter_name, steps=2)
    assert belief_components(ekf) is None
    msg = step_belief(StepRecord(2, ekf.x, ekf.P, outcome=outcome), 'map')
    assert len(msg.components) == 0 and msg.ambiguous is False
    w, m, P = components_from_msg(msg)
    assert (w.shape, m.shape, P.shape) == ((0,), (0, 2), (0, 2, 2))


@pytest.mark.parametrize('change, field', [
    ({'weight': 0.0}, 'executed.components[1].weight'),
    ({'weight': float('nan')}, 'executed.components[1].weight'),
    ({'mean': [1.0]}, 'executed.components[1].mean'),
    ({'covariance': [1.0, 0.0, 0.0, float('inf')]}, 'executed.components[1].covariance'),
    ({'covariance': [1.0, 0.0, 1.0]}, 'executed.components[1].covariance'),
    ({'weight': 0.25}, 'executed.components'),  # 0.5 + 0.25: not a mixture
])
def test_malformed_components_are_refused_naming_the_field(change, field):
    good = {'weight': 0.5, 'mean': [1.0, 2.0], 'covariance': [1.0, 0.0, 0.0, 1.0]}
    msg = BeliefState(mean=[1.0, 2.0], covariance=[1.0, 0.0, 0.0, 1.0],
                      components=[BeliefComponent(**good), BeliefComponent(**{**good,
                                                                              **change})])
    with pytest.raises(ProblemError) as info:
        components_from_msg(msg, 'executed')
    assert str(info.value).startswith(field), str(info.value)


#: BeliefState as recorded before issue 22 (comments left out): no components, no flag.
OLD_BELIEF_STATE = """std_msgs/Header header
uint32 step
float64[] mean
float64[] covariance
"""


def test_a_belief_of_the_old_definition_reads_without_components():
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(OLD_BELIEF_STATE, 'og_interfaces_msgs/msg/BeliefState'))
    old = store.types['og_interfaces_msgs/msg/BeliefState']
    header = store.types['std_msgs/msg/Header']
    time = store.types['builtin_interfaces/msg/Time']
    msg = old(header=header(stamp=time(sec=3, nanosec=5), frame_id='map'), step=2,
              mean=np.array([1.0, 2.0]), covariance=np.array([1.0, 0.0, 0.0, 4.0]))
    decoded = store.deserialize_cdr(store.serialize_cdr(msg, old.__msgtype__), old.__msgtype__)
    stamped = _stamped(decoded, 99)
    assert stamped.components[0].shape == (0,) and stamped.ambiguous is False
    assert stamped.step == 2 and stamped.mean.tolist() == [1.0, 2.0]


def _mixture(i: int):
    """``i`` components of a 2-state belief (0: one Gaussian)."""
    w = np.arange(i, 0, -1, dtype=float)
    return (w / w.sum(), np.arange(2 * i, dtype=float).reshape(i, 2) - 0.5,
            np.array([[[1.0 + k, 0.125], [0.125, 2.0]] for k in range(i)]).reshape(i, 2, 2))


def _same_beliefs(got, sent) -> None:
    for a, b in zip(got, sent, strict=True):
        assert (a.step, list(a.mean), list(a.covariance), a.ambiguous) == \
            (b.step, list(b.mean), list(b.covariance), b.ambiguous)
        assert [(c.weight, list(c.mean), list(c.covariance)) for c in a.components] == \
            [(c.weight, list(c.mean), list(c.covariance)) for c in b.components]


@pytest.mark.parametrize('frame_id', ['map', 'odom_x'])  # two header lengths (offsets)
def test_fast_cdr_bytes_decode_with_rosbags_with_and_without_components(frame_id):
    store = project_typestore()
    beliefs = [belief_to_msg([0.5 * i, -1.0], np.diag([1.0, 2.0 + i]), i, frame_id=frame_id,
                             components=_mixture(c), ambiguous=bool(c % 2))
               for i, c in enumerate([0, 2, 0, 0, 3, 1, 0])]
    for msg in beliefs:  # alone: empty and non-empty
        decoded = store.deserialize_cdr(wire_bytes(msg),
                                        'og_interfaces_msgs/msg/BeliefState')
        _same_beliefs([decoded], [msg])
    # In a trajectory (empty and non-empty next to each other, then the controls) ...
    problem = load_scenario('paper_range_squared')
    traj = trajectory_to_msg(problem, np.zeros((3, 2)), np.tile(np.eye(2), (3, 1, 1)),
                             np.full((2, 2), 0.25), 'tlqg', frame_id=frame_id)
    traj.beliefs = beliefs
    decoded = store.deserialize_cdr(wire_bytes(traj),
                                    'og_interfaces_msgs/msg/BeliefTrajectory')
    _same_beliefs(decoded.beliefs, beliefs)
    assert list(decoded.controls) == [0.25] * 4 and decoded.plan_id == traj.plan_id
    # ... and in the action feedback (fields after the belief).
    for belief in beliefs[:2]:
        feedback = Execute.Feedback(step=3, estimate=belief, planned_trace=0.5,
                                    executed_trace=0.75, plan_id='p', event='replanned')
        decoded = store.deserialize_cdr(wire_bytes(feedback),
                                        'og_interfaces_msgs/action/Execute_Feedback')
        _same_beliefs([decoded.estimate], [belief])
        assert (decoded.executed_trace, decoded.plan_id, decoded.event) == \
            (0.75, 'p', 'replanned')


def test_the_reports_bag_reading_gives_the_components_back(tmp_path):
    """A bag of ``executed_belief`` (Fast-CDR bytes) read the way og-report reads it."""
    sent = [belief_to_msg([0.5 * i, -1.0], np.diag([1.0, 2.0 + i]), i,
                          components=_mixture(c), ambiguous=c > 1)
            for i, c in enumerate([1, 0, 3, 2, 0])]
    path = tmp_path / 'bag'
    with BagWriter(path, 'mcap') as writer:
        writer.add_topic('/executed_belief', 'og_interfaces_msgs/msg/BeliefState',
                         [qos_profile('reliable')])
        for i, msg in enumerate(sent):
            writer.write('/executed_belief', 1_000 + i, wire_bytes(msg))
    beliefs, source, from_feedback = _beliefs(read_bag(path))
    assert source == 'ROS execution (/executed_belief)' and not from_feedback
    assert len(beliefs) == len(sent)
    for got, msg in zip(beliefs, sent):
        w, m, P = got.components
        want = components_from_msg(msg)
        assert (w.tolist(), m.tolist(), P.tolist()) == tuple(a.tolist() for a in want)
        assert got.ambiguous == msg.ambiguous and got.step == msg.step
