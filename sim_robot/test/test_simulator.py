"""Tests of the pure simulator (no ROS, no messages).

Reproducibility from the seed, the statistics of the sampled noises against their
covariances, exactness with the noise off, the state-on-a-landmark case, malformed controls
and the lockstep classification.
"""
from __future__ import annotations

import numpy as np
import pytest

from og_planner.core.models.errors import ObservationSingularityError, ProblemError
from og_planner.core.models.problem import PlanningProblem

from og_planner.core.execution.simulation import RobotSimulator
from og_planner.core.models.geometry import yaw_to_quaternion

from sim_robot.stepping import CommandAction, classify_command, planar_pose


def make_problem(**changes) -> PlanningProblem:
    """Build a small single-integrator problem with correlated noises and two landmarks."""
    fields = dict(
        start_mean=[0.5, -1.0],
        initial_covariance=[[0.04, 0.01], [0.01, 0.02]],
        goal=[1.0, 1.0], goal_radius=0.5, horizon=5, control_bound=1.0,
        control_weight=np.zeros((2, 2)),
        process_noise=[[0.09, -0.02], [-0.02, 0.05]],
        measurement_noise=0.01,
        motion_model='single_integrator', observation_model='range_squared',
        landmarks=[[1.0, 0.0], [-1.0, 2.0]], landmark_ids=[7, 3],
    )
    fields.update(changes)
    return PlanningProblem(**fields)


def run(sim: RobotSimulator, controls) -> list:
    return [sim.step(u) for u in controls]


CONTROLS = [[0.1, 0.2], [0.0, -0.3], [0.25, 0.25], [-0.1, 0.0]]


def test_same_seed_same_run_and_reset_reseeds():
    a, b = RobotSimulator(make_problem(), seed=5), RobotSimulator(make_problem(), seed=5)
    np.testing.assert_array_equal(a.state, b.state)
    ra, rb = run(a, CONTROLS), run(b, CONTROLS)
    for x, y in zip(ra, rb):
        np.testing.assert_array_equal(x.state, y.state)
        np.testing.assert_array_equal(x.measurement.values, y.measurement.values)
    c = RobotSimulator(make_problem(), seed=6)
    assert not np.allclose(c.state, RobotSimulator(make_problem(), seed=5).state)
    # reset(seed=5) replays the seed-5 run from its start; seed -1 keeps the stream going.
    x0 = a.reset(seed=5)
    np.testing.assert_array_equal(x0, RobotSimulator(make_problem(), seed=5).state)
    assert a.step_index == 0 and a.last_measurement is None
    replay = run(a, CONTROLS)
    np.testing.assert_array_equal(replay[-1].state, ra[-1].state)
    before = a.rng.bit_generator.state
    a.reset(seed=-1)
    assert a.rng.bit_generator.state != before  # x_0 was drawn from the kept generator


def test_given_state_and_invalid_resets_change_nothing():
    sim = RobotSimulator(make_problem(), seed=1)
    sim.step([0.1, 0.1])
    np.testing.assert_array_equal(sim.reset([2.0, 3.0], seed=9), [2.0, 3.0])
    assert sim.step_index == 0
    sim.step([0.1, 0.1])
    for state, seed, field in (([1.0], 0, 'state'), ([np.nan, 0.0], 0, 'state'),
                               ([1.0, 2.0, 3.0], -1, 'state'), ([], -2, 'seed')):
        with pytest.raises(ProblemError, match=field):
            sim.reset(state, seed=seed)
        assert sim.step_index == 1


def test_noise_statistics_match_covariances():
    problem = make_problem(distance_coeff=0.05)
    sim = RobotSimulator(problem, seed=123)
    draws = 4000
    x0 = np.array([sim.reset() for _ in range(draws)])
    np.testing.assert_allclose(x0.mean(axis=0), problem.start_mean, atol=0.01)
    np.testing.assert_allclose(np.cov(x0.T), problem.initial_covariance, atol=0.004)
    # Process noise: x_{t+1} - x_t - u_t = w_t for the single integrator, from a fixed state.
    # Measurement noise: z - h(x) at x_{t+1}, variance sigma_nu + c r^2 at x_{t+1}: the
    # standardized residuals have unit variance.
    start = np.array([0.2, 0.4])
    w, nu = [], []
    for _ in range(draws):
        sim.reset(start)
        res = sim.step([0.0, 0.0])
        w.append(res.state - start)
        r2 = np.sum((res.state - problem.landmarks) ** 2, axis=1)
        variance = problem.measurement_noise + 0.05 * r2
        np.testing.assert_allclose(res.measurement.variances, variance, rtol=1e-12)
        nu.append((res.measurement.values - sim.observation.h(res.state)) / np.sqrt(variance))
    np.testing.assert_allclose(np.cov(np.array(w).T), problem.process_noise, atol=0.008)
    np.testing.assert_allclose(np.array(nu).var(axis=0), [1.0, 1.0], atol=0.08)
    np.testing.assert_allclose(np.array(nu).mean(axis=0), [0.0, 0.0], atol=0.05)
    assert abs(np.corrcoef(np.array(nu).T)[0, 1]) < 0.06  # independent per landmark


def test_zero_noise_is_exact():
    problem = make_problem(distance_coeff=0.02)
    sim = RobotSimulator(problem, seed=4, simulate_noise=False)
    np.testing.assert_array_equal(sim.state, problem.start_mean)
    x = np.array(problem.start_mean)
    for t, u in enumerate(CONTROLS, start=1):
        res = sim.step(u)
        x = sim.motion.f(x, np.array(u))
        assert res.step == t
        np.testing.assert_array_equal(res.state, x)
        np.testing.assert_array_equal(res.measurement.values, sim.observation.h(x))
        np.testing.assert_array_equal(res.measurement.variances, np.diag(sim.observation.R(x)))
        assert res.measurement.model == 'range_squared'
        assert res.measurement.landmark_ids.tolist() == [7, 3]
    np.testing.assert_array_equal(sim.reset(), problem.start_mean)


def test_unicycle_pose_and_quaternion():
    problem = make_problem(motion_model='unicycle', start_mean=[0.0, 0.0, np.pi / 2],
                           initial_covariance=np.eye(3) * 0.01, process_noise=np.eye(3) * 0.01)
    sim = RobotSimulator(problem, simulate_noise=False)
    res = sim.step([1.0, 0.5])
    np.testing.assert_allclose(res.state, [0.0, 1.0, np.pi / 2 + 0.5], atol=1e-15)
    x, y, yaw = planar_pose(res.state, 'unicycle')
    assert yaw == res.state[2]
    qx, qy, qz, qw = yaw_to_quaternion(yaw)
    assert np.isclose(qz ** 2 + qw ** 2, 1.0) and np.isclose(2 * np.arctan2(qz, qw), yaw)
    assert planar_pose([1.0, 2.0], 'single_integrator') == (1.0, 2.0, 0.0)


def test_bearing_sensor_on_a_landmark_gives_no_measurement():
    problem = make_problem(observation_model='bearing', start_mean=[0.0, 0.0])
    sim = RobotSimulator(problem, simulate_noise=False)
    res = sim.step([1.0, 0.0])  # onto landmark 7 at (1, 0): its bearing is undefined
    assert res.step == 1 and res.measurement is None
    assert isinstance(res.singularity, ObservationSingularityError)
    assert res.singularity.landmark_id == 7 and sim.last_measurement is None
    assert sim.step([0.5, 0.0]).measurement is not None  # and it goes on
    # range and range-squared are defined on a landmark (0): the sensor measures
    for kind in ('range', 'range_squared'):
        sq = RobotSimulator(make_problem(observation_model=kind, start_mean=[0.0, 0.0]),
                            simulate_noise=False)
        res = sq.step([1.0, 0.0])
        assert res.singularity is None and res.measurement.values[0] == 0.0
    # with noise on, the stream does not depend on the singularity (nu is drawn anyway)
    a = RobotSimulator(problem, seed=2)
    b = RobotSimulator(make_problem(observation_model='range_squared', start_mean=[0.0, 0.0]),
                       seed=2)
    np.testing.assert_array_equal(run(a, CONTROLS)[-1].state, run(b, CONTROLS)[-1].state)


def test_malformed_controls_are_rejected_without_stepping():
    sim = RobotSimulator(make_problem(), seed=0)
    for bad in ([1.0], [1.0, 2.0, 3.0], [np.nan, 0.0], [0.0, np.inf]):
        with pytest.raises(ProblemError, match='values'):
            sim.step(bad)
    assert sim.step_index == 0


def test_classify_command():
    assert classify_command(0, 0) is CommandAction.APPLY
    assert classify_command(0, 1) is CommandAction.IGNORE
    assert classify_command(3, 3) is CommandAction.APPLY
    assert classify_command(3, 2) is CommandAction.RETRANSMISSION
    assert classify_command(3, 1) is CommandAction.IGNORE
    assert classify_command(3, 4) is CommandAction.IGNORE
