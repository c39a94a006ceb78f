"""The problem through ROS: messages and parameters of every bundled scenario (issue 17).

Round trips problem -> message -> problem and problem -> parameters -> problem to 1e-12 for
every scenario (the diff-drive ones carry ``time_step``, ``bearing_noise`` and
``landmark_covariances``), and the refusals of bad beacon covariances and bearing noises,
each naming the message field or the parameter. No ROS graph (message classes only).
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip('og_interfaces_msgs.msg')

from og_interfaces_msgs.msg import Landmark, RobotInfo
from og_interfaces_msgs.msg import PlanningProblem as PlanningProblemMsg

from og_planner.core.models.errors import ProblemError
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.scenarios import SCENARIOS, load_scenario
from og_planner.ros import conversions, problem_parameters

TOL = 1e-12


def _covariances(problem: PlanningProblem) -> np.ndarray:
    """Landmark covariances with None as zeros (both mean: known exactly)."""
    if problem.landmark_covariances is None:
        return np.zeros((len(problem.landmarks), 2, 2))
    return np.asarray(problem.landmark_covariances, dtype=float)


def assert_same_problem(got: PlanningProblem, want: PlanningProblem,
                        initial_controls: bool = True) -> None:
    """Every field equal (numbers to 1e-12; ``name`` is not carried by a message)."""
    for name in ('start_mean', 'initial_covariance', 'goal', 'control_weight', 'process_noise',
                 'landmarks', 'landmark_ids'):
        np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=0, atol=TOL,
                                   err_msg=name)
    for name in ('goal_radius', 'control_bound', 'measurement_noise', 'distance_coeff',
                 'bearing_noise'):
        assert getattr(got, name) == pytest.approx(getattr(want, name), rel=0, abs=TOL), name
    for name in ('horizon', 'motion_model', 'observation_model'):
        assert getattr(got, name) == getattr(want, name), name
    assert got.motion_params == pytest.approx(want.motion_params, abs=TOL)
    np.testing.assert_allclose(_covariances(got), _covariances(want), rtol=0, atol=TOL)
    assert got.motion().n_x == want.motion().n_x
    if initial_controls:
        if want.initial_controls is None:
            assert got.initial_controls is None
        else:
            np.testing.assert_allclose(got.initial_controls, want.initial_controls, rtol=0,
                                       atol=TOL)


@pytest.mark.parametrize('name', SCENARIOS)
def test_message_round_trip_of_every_scenario(name):
    problem = load_scenario(name)
    msg = conversions.problem_to_msg(problem)
    assert msg.bearing_noise == problem.bearing_noise
    assert msg.time_step == problem.motion_params.get('dt', 0.0)
    # A trajectory carries the full problem.
    assert_same_problem(conversions._problem_from_full_msg(msg), problem,
                        initial_controls=False)
    # A request with every field given overrides defaults of another robot.
    other = load_scenario('paper_range_squared' if problem.motion_model == 'unicycle'
                          else 'diff_drive_range_bearing')
    got = conversions.problem_from_msg(msg, other)
    if problem.bearing_noise == 0.0:  # 0 in a request: the default's (unused by the model)
        assert got.bearing_noise == other.bearing_noise
        got.bearing_noise = 0.0
    assert_same_problem(got, problem, initial_controls=False)
    # An empty request is the default problem.
    assert_same_problem(conversions.problem_from_msg(PlanningProblemMsg(), problem), problem)


@pytest.mark.parametrize('name', SCENARIOS)
def test_trajectory_round_trip_of_every_scenario(name):
    problem = load_scenario(name)
    K, n = problem.horizon, problem.motion().n_x
    rng = np.random.default_rng(3)
    states = rng.normal(size=(K + 1, n))
    A = rng.normal(size=(K + 1, n, n))
    covariances = A @ np.swapaxes(A, 1, 2)
    controls = rng.normal(size=(K, problem.motion().n_u))
    msg = conversions.trajectory_to_msg(problem, states, covariances, controls, 'tlqg')
    got, s, c, u = conversions.trajectory_from_msg(msg)
    assert_same_problem(got, problem, initial_controls=False)
    for a, b in ((s, states), (c, covariances), (u, controls)):
        np.testing.assert_allclose(a, b, rtol=0, atol=TOL)


@pytest.mark.parametrize('name', SCENARIOS)
def test_parameter_round_trip_of_every_scenario(name):
    problem = load_scenario(name)
    values = problem_parameters.problem_to_parameters(problem)
    assert set(values) == set(problem_parameters.PARAMETER_FIELDS)
    assert len(values['landmark_covariances']) in (0, 4 * len(problem.landmarks))
    assert values['bearing_noise'] == problem.bearing_noise
    # Without a base (every parameter given) and over another robot's base.
    assert_same_problem(problem_parameters.problem_from_parameters(values), problem)
    other = load_scenario('paper_range' if problem.motion_model == 'unicycle'
                          else 'diff_drive_range_bearing')
    assert_same_problem(problem_parameters.problem_from_parameters(values, other), problem)


def test_partial_requests_and_parameters_keep_or_replace_the_beacon_noise():
    base = load_scenario('diff_drive_range_bearing')
    # No landmarks in the request: the default's covariances stay; landmarks given: theirs.
    msg = PlanningProblemMsg(horizon=120)
    got = conversions.problem_from_msg(msg, base)
    np.testing.assert_array_equal(got.landmark_covariances, base.landmark_covariances)
    assert got.motion_params == {'dt': 0.05} and got.bearing_noise == 0.003
    msg.landmarks = [Landmark(id=7)]
    msg.landmarks[0].position.x, msg.landmarks[0].position.y = 1.0, 1.0
    msg.bearing_noise, msg.time_step = 0.01, 0.1
    got = conversions.problem_from_msg(msg, base)
    assert got.landmark_covariances is None and list(got.landmark_ids) == [7]
    assert got.bearing_noise == 0.01 and got.motion_params == {'dt': 0.1}
    # A single-integrator request over a unicycle default drops the time step.
    paper = conversions.problem_to_msg(load_scenario('paper_range'))
    assert conversions.problem_from_msg(paper, base).motion_params == {}
    # Parameters: [] and zeros both mean known exactly; time_step 0 keeps the base's dt.
    values = problem_parameters.problem_to_parameters(base)
    for known in ([], [0.0] * 12):
        got = problem_parameters.problem_from_parameters(
            {**values, 'landmark_covariances': known, 'time_step': 0.0}, base)
        assert got.landmark_covariances is None and got.motion_params == {'dt': 0.05}


def _bad_message(problem: PlanningProblem, index: int, covariance) -> PlanningProblemMsg:
    msg = conversions.problem_to_msg(problem)
    msg.landmarks[index].covariance = [float(v) for v in np.reshape(covariance, 4)]
    return msg


@pytest.mark.parametrize('covariance, reason', [
    ([[0.01, 0.0], [0.0, 0.04]], 'isotropic'),       # anisotropic, measured both ways
    ([[0.01, 0.005], [0.005, 0.01]], 'isotropic'),
    ([[0.01, 0.0], [0.0, -0.01]], 'semidefinite'),   # not PSD
    ([[0.01, 0.02], [0.0, 0.01]], 'symmetric'),
])
def test_bad_landmark_covariances_are_refused_naming_the_field(covariance, reason):
    problem = load_scenario('diff_drive_range_bearing')
    msg = _bad_message(problem, 1, covariance)
    for convert in (lambda: conversions._problem_from_full_msg(msg),
                    lambda: conversions.problem_from_msg(msg, problem)):
        with pytest.raises(ProblemError, match=reason) as err:
            convert()
        assert str(err.value).startswith('problem.landmarks[1].covariance'), err.value
        assert err.value.field == 'problem.landmarks[1].covariance'
    values = problem_parameters.problem_to_parameters(problem)
    flat = list(values['landmark_covariances'])
    flat[4:8] = np.reshape(covariance, 4).tolist()
    with pytest.raises(ProblemError, match=reason) as err:
        problem_parameters.problem_from_parameters({**values, 'landmark_covariances': flat})
    assert str(err.value).startswith('landmark_covariances[1]'), err.value


def test_anisotropic_covariance_is_fine_for_a_single_kind():
    problem = load_scenario('diff_drive_range_bearing').copy(observation_model='range',
                                                              bearing_noise=0.0)
    msg = _bad_message(problem, 0, [[0.01, 0.002], [0.002, 0.04]])
    got = conversions._problem_from_full_msg(msg)
    np.testing.assert_allclose(got.landmark_covariances[0], [[0.01, 0.002], [0.002, 0.04]])


@pytest.mark.parametrize('change, field', [
    ({'landmark_covariances': [0.01] * 5}, 'landmark_covariances'),     # wrong count
    ({'landmark_covariances': [0.01, 0.0, 0.0, 0.01]}, 'landmark_covariances'),
    ({'landmark_covariances': [float('nan')] * 12}, 'landmark_covariances'),
    ({'bearing_noise': 0.0}, 'bearing_noise'),                           # range_bearing needs it
    ({'bearing_noise': -1.0}, 'bearing_noise'),
    ({'time_step': -0.05}, 'time_step'),
    ({'time_step': float('inf')}, 'time_step'),
    ({'time_step': 'fast'}, 'time_step'),
])
def test_bad_parameters_are_refused_naming_the_parameter(change, field):
    values = problem_parameters.problem_to_parameters(load_scenario('diff_drive_range_bearing'))
    with pytest.raises(ProblemError) as err:
        problem_parameters.problem_from_parameters({**values, **change})
    assert str(err.value).startswith(field), err.value


@pytest.mark.parametrize('change, field', [
    ({'bearing_noise': -1.0}, 'problem.bearing_noise'),
    ({'time_step': -0.05}, 'problem.time_step'),
])
def test_bad_request_fields_are_refused_naming_the_field(change, field):
    problem = load_scenario('diff_drive_range_bearing')
    msg = conversions.problem_to_msg(problem)
    for name, value in change.items():
        setattr(msg, name, value)
    for convert in (lambda: conversions._problem_from_full_msg(msg),
                    lambda: conversions.problem_from_msg(msg, problem)):
        with pytest.raises(ProblemError) as err:
            convert()
        assert str(err.value).startswith(field), err.value


def test_landmarks_of_robot_info_and_of_old_messages():
    problem = load_scenario('diff_drive_range_bearing')
    info = RobotInfo(landmarks=conversions.landmarks_to_msg(problem),
                     bearing_noise=problem.bearing_noise, time_step=0.05)
    positions, ids, covariances = conversions.landmarks_from_msg(info.landmarks)
    np.testing.assert_array_equal(positions, problem.landmarks)
    np.testing.assert_array_equal(ids, problem.landmark_ids)
    np.testing.assert_array_equal(covariances, problem.landmark_covariances)
    # All zeros (the default of the field): known exactly.
    assert conversions.landmarks_from_msg([Landmark(id=3)])[2] is None

    class OldLandmark:  # decoded from a bag recorded before Landmark.covariance existed
        def __init__(self):
            self.id = 4
            self.position = Landmark().position

    positions, ids, covariances = conversions.landmarks_from_msg([OldLandmark()])
    assert covariances is None and list(ids) == [4] and positions.shape == (1, 2)
    bad = conversions.landmarks_to_msg(problem)
    bad[2].covariance[0] = float('nan')
    with pytest.raises(ProblemError, match=r'robot_info.landmarks\[2\].covariance'):
        conversions.landmarks_from_msg(bad, 'robot_info.landmarks')
