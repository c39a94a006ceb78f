"""The timed true system (:mod:`og_planner.core.execution.base_driver`), without ROS.

Math against closed forms and the motion models themselves: the held command integrated
with ``partial(fraction)``, the timeout, the schedule of the streams, the odometry's
dead reckoning and its covariance, the process noise per step.
"""
from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from og_planner.core.execution.base_driver import (BaseDriver, DriverTiming, WheelOdometry,
                                                   control_to_twist, stream_rows,
                                                   twist_jacobian, twist_to_control)
from og_planner.core.execution.simulation import RobotSimulator
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.motion_model import SingleIntegrator, Unicycle
from og_planner.core.models.scenarios import load_scenario


def _unicycle_problem(dt=0.05, **changes):
    base = load_scenario('paper_range_squared')
    fields = dict(motion_model='unicycle', motion_params={'dt': dt}, start_mean=[0.3, -0.2, 0.4],
                  initial_covariance=np.eye(3) * 0.01, process_noise=np.eye(3) * 1e-3,
                  goal=[0.3, -0.2], initial_controls=None, control_weight=np.zeros((2, 2)))
    fields.update(changes)
    return dataclasses.replace(base, **fields)


def test_twist_conversions_round_trip():
    si, uni = SingleIntegrator(), Unicycle(0.1)
    np.testing.assert_allclose(twist_to_control(si, 0.4, -0.2, 9.0, 0.05), [0.02, -0.01])
    np.testing.assert_allclose(twist_to_control(uni, 0.4, 5.0, -0.3, 0.1), [0.4, -0.3])
    assert control_to_twist(si, [0.02, -0.01], 0.05) == pytest.approx((0.4, -0.2, 0.0))
    assert control_to_twist(uni, [0.4, -0.3], 0.1) == (0.4, 0.0, -0.3)
    np.testing.assert_array_equal(twist_jacobian(si, 0.05), 0.05 * np.eye(2))
    np.testing.assert_array_equal(twist_jacobian(uni, 0.1), np.eye(2))


def test_held_unicycle_command_equals_the_core_integration():
    """Zero noise: n grid steps = the unicycle's partial(h / dt) applied n times."""
    problem = _unicycle_problem(dt=0.05)
    timing = DriverTiming(rate_hz=50.0, cmd_timeout=10.0, odom_rate=50.0)
    driver = BaseDriver(problem, timing, simulate_noise=False)
    u = np.array([0.3, 0.7])
    driver.command(u, time=0.0)
    ticks = driver.advance_to(1.0)
    assert len(ticks) == 50 and ticks[-1].step == 50
    assert ticks[-1].time == pytest.approx(1.0, abs=1e-12)
    part = Unicycle(0.05).partial((1 / 50) / 0.05)
    x = np.array(problem.start_mean, dtype=float)
    for _ in range(50):
        x = part.f(x, u)
    np.testing.assert_allclose(driver.state, x, rtol=1e-12, atol=0)
    # The odometry dead-reckons the same from the identity: the pose relative to x_0.
    odo = np.zeros(3)
    for _ in range(50):
        odo = part.f(odo, u)
    np.testing.assert_allclose(driver.odometry.pose, odo, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(driver.odometry.covariance, np.zeros((3, 3)))
    assert driver.odometry.twist == (0.3, 0.0, 0.7)


def test_single_integrator_twist_is_a_velocity():
    """A twist is a velocity: u = v step_duration per plan step; in T seconds it moves v T."""
    problem = load_scenario('paper_range_squared')
    timing = DriverTiming(rate_hz=50.0, control_rate=20.0, cmd_timeout=10.0)
    driver = BaseDriver(problem, timing, simulate_noise=False)
    assert driver.step_duration == pytest.approx(0.05) and driver.fraction == pytest.approx(0.4)
    v = np.array([0.4, -0.2])
    driver.command(twist_to_control(driver.motion, *v, 0.0, driver.step_duration), time=0.0)
    driver.advance_to(2.0)
    np.testing.assert_allclose(driver.state, np.asarray(problem.start_mean) + 2.0 * v,
                               rtol=1e-12)


def test_a_rate_below_the_plan_rate_splits_into_sub_steps():
    problem = load_scenario('paper_range_squared')
    driver = BaseDriver(problem, DriverTiming(rate_hz=8.0, control_rate=20.0, cmd_timeout=10),
                        simulate_noise=False)
    assert driver.fraction == pytest.approx(2.5 / 3)  # h = 2.5 plan steps in 3 sub-steps
    driver.command([0.01, 0.0], time=0.0)
    driver.advance_to(1.0)
    np.testing.assert_allclose(driver.state, np.asarray(problem.start_mean) + [0.2, 0.0],
                               rtol=1e-12)


def test_cmd_timeout_zeroes_the_command():
    problem = load_scenario('paper_range_squared')
    driver = BaseDriver(problem, DriverTiming(rate_hz=50.0, cmd_timeout=0.5),
                        simulate_noise=False)
    driver.command([0.01, 0.0], time=0.0)
    ticks = driver.advance_to(2.0)
    moving = [t for t in ticks if t.control[0] != 0.0]
    assert len(moving) == 25  # steps starting at 0, 0.02, ..., 0.48
    assert [t.step for t in ticks if t.timed_out] == [26]
    np.testing.assert_allclose(driver.state, np.asarray(problem.start_mean) + [0.01 * 10, 0.0],
                               rtol=1e-12)  # 25 steps of 0.4 plan steps
    assert not driver.held_control.any()


def test_streams_at_their_rates():
    problem = load_scenario('paper_range_squared')
    timing = DriverTiming(rate_hz=50.0, odom_rate=50.0, range_rate=10.0, bearing_rate=5.0)
    driver = BaseDriver(problem, timing, seed=1)
    ticks = driver.advance_to(3.0)
    assert sum(t.odometry is not None for t in ticks) == 150
    ranges = [t for t in ticks if t.samples]
    assert len(ranges) == 30 and all(t.step % 5 == 0 for t in ranges)
    s = ranges[0].samples[0]
    assert s.stream == 'range' and s.kinds == ('range_squared',) * 3
    np.testing.assert_array_equal(s.landmark_ids, [0, 1, 2])
    np.testing.assert_allclose(s.variances, problem.measurement_noise)
    bearing = dataclasses.replace(problem, observation_model='bearing')
    ticks = BaseDriver(bearing, timing).advance_to(3.0)
    assert sum(bool(t.samples) for t in ticks) == 15
    # An odometry rate above the integration rate: once per step.
    fast = BaseDriver(problem, dataclasses.replace(timing, odom_rate=200.0))
    assert all(t.odometry is not None for t in fast.advance_to(1.0))


def test_mixed_rows_split_into_streams():
    """A model with row_kinds (range + bearing per beacon) has both streams."""
    obs = SimpleNamespace(kind='range_bearing', n_z=4,
                          row_kinds=np.array(['range', 'range', 'bearing', 'bearing']))
    rows = stream_rows(obs)
    assert sorted(rows) == ['bearing', 'range']
    np.testing.assert_array_equal(rows['range'], [0, 1])
    np.testing.assert_array_equal(rows['bearing'], [2, 3])


def test_odometry_covariance_is_the_integrated_twist_noise():
    """Single integrator: N steps of h v-noise give P = N h^2 sigma^2 (and so does the data)."""
    problem = load_scenario('paper_range_squared')
    sigma = (0.05, 0.02)
    timing = DriverTiming(rate_hz=50.0, odom_twist_noise=sigma)
    errors = []
    for seed in range(300):
        driver = BaseDriver(problem, timing, seed=seed)
        driver.advance_to(1.0)
        errors.append(driver.odometry.pose)  # commanded zero: the pose is the error
    expected = np.diag(50 * (1 / 50) ** 2 * np.square(sigma))
    np.testing.assert_allclose(driver.odometry.covariance, expected, rtol=1e-12)
    np.testing.assert_allclose(driver.odometry.twist_variance, np.square(sigma))
    sample = np.cov(np.array(errors).T)
    np.testing.assert_allclose(np.diag(sample), np.diag(expected), rtol=0.25)


def test_unicycle_odometry_covariance_propagates_through_the_heading():
    odo = WheelOdometry(Unicycle(0.1))
    part = Unicycle(0.1).partial(0.5)
    Q = np.diag([0.01, 0.04])
    for _ in range(10):
        odo.integrate(part, np.array([1.0, 0.0]), Q)
    P = odo.covariance
    assert P[1, 1] > 0 and P[1, 2] > 0  # heading noise becomes lateral error
    np.testing.assert_allclose(P[2, 2], 10 * 0.05 ** 2 * 0.04)
    np.testing.assert_allclose(P, P.T)


def test_process_noise_per_step_is_fraction_sigma_w():
    problem = load_scenario('paper_range_squared')  # Sigma_w = diag(0.3, 0.1)
    driver = BaseDriver(problem, DriverTiming(rate_hz=50.0, control_rate=20.0), seed=2)
    states = [driver.state] + [t.state for t in driver.advance_to(80.0)]
    increments = np.diff(np.array(states), axis=0)
    np.testing.assert_allclose(np.cov(increments.T), 0.4 * np.diag([0.3, 0.1]), rtol=0.1,
                               atol=0.004)


def test_reset_draws_the_lockstep_x0_and_refusals_keep_the_state():
    problem = load_scenario('paper_range_squared')
    driver = BaseDriver(problem, DriverTiming(), seed=7)
    np.testing.assert_array_equal(driver.state, RobotSimulator(problem, seed=7).state)

    def inside(x):
        if abs(x[0]) > 1.0:
            raise ProblemError.for_field('state', x, 'outside')

    driver = BaseDriver(problem, DriverTiming(cmd_timeout=10.0), simulate_noise=False,
                        state_check=inside)
    driver.reset([0.99, 0.0])
    driver.command([0.02, 0.0], time=0.0)
    ticks = driver.advance_to(0.1)
    refused = [t for t in ticks if t.refused is not None]
    assert refused and not driver.held_control.any()
    assert driver.state[0] <= 1.0
    with pytest.raises(ProblemError, match='rate_hz'):
        DriverTiming(rate_hz=0.0)
    with pytest.raises(ProblemError, match='odom_twist_noise'):
        DriverTiming(odom_twist_noise=(-1.0, 0.0))


def test_retime_and_rebase_move_the_grid():
    problem = load_scenario('paper_range_squared')
    driver = BaseDriver(problem, DriverTiming(rate_hz=50.0), simulate_noise=False)
    driver.advance_to(0.5)
    driver.retime(DriverTiming(rate_hz=10.0))
    assert driver.time == pytest.approx(0.5) and len(driver.advance_to(1.0)) == 5
    driver.rebase(100.0)
    assert driver.advance_to(99.0) == [] and len(driver.advance_to(100.25)) == 2
