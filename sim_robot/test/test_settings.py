"""Tests of the parameter settings the node's callbacks rely on (no ROS graph).

Defaults equal the scenario; overrides apply; each bad value is refused with a message that
starts with the parameter's name.
"""
from __future__ import annotations

import re

import numpy as np
import pytest

pytest.importorskip('og_interfaces_msgs.msg')

from og_planner.ros.problem_parameters import SYSTEM_PARAMETERS
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.scenarios import load_scenario

from sim_robot.settings import parameter_specs, settings_from_parameters

SCENARIO = load_scenario('paper_range_squared')


def default_values() -> dict:
    return {p.name: p.default for p in parameter_specs(SCENARIO)[1:]}


def test_specs_cover_the_shared_parameters_and_are_documented():
    specs = parameter_specs(SCENARIO)
    names = [p.name for p in specs]
    assert names[0] == 'scenario' and specs[0].read_only
    assert set(SYSTEM_PARAMETERS) <= set(names)
    assert len(names) == len(set(names)) and all(p.description for p in specs)


def test_defaults_are_the_scenario():
    settings = settings_from_parameters(default_values(), SCENARIO)
    assert settings.mode == 'lockstep' and settings.seed == 0 and settings.simulate_noise
    assert (settings.frame_id, settings.sensor_frame_id) == ('map', 'base_link')
    p = settings.problem
    for name in ('start_mean', 'initial_covariance', 'process_noise', 'landmarks',
                 'landmark_ids'):
        np.testing.assert_array_equal(getattr(p, name), getattr(SCENARIO, name))
    assert p.measurement_noise == SCENARIO.measurement_noise
    assert p.observation_model == SCENARIO.observation_model


def test_empty_means_the_scenario_and_overrides_apply():
    values = default_values()
    values.update(start_mean=[], motion_model='', landmark_ids=[])
    assert settings_from_parameters(values, SCENARIO).problem.start_mean.tolist() == [-1.5, -0.5]
    values.update(observation_model='range', start_mean=[5.0, 5.0],
                  initial_covariance=[0.1, 0.0, 0.0, 0.2], process_noise=[0.0] * 4,
                  measurement_noise=0.5, distance_noise_coeff=0.01,
                  landmark_positions=[1.0, 1.0, 2.0, 2.0, 3.0, 0.0, 4.0, 4.0])
    p = settings_from_parameters(values, SCENARIO).problem
    assert p.observation_model == 'range' and p.measurement_noise == 0.5
    assert p.distance_coeff == 0.01 and p.start_mean.tolist() == [5.0, 5.0]  # goal irrelevant
    assert p.landmarks.shape == (4, 2) and p.landmark_ids.tolist() == [0, 1, 2, 3]
    np.testing.assert_array_equal(p.initial_covariance, [[0.1, 0.0], [0.0, 0.2]])
    values.update(landmark_ids=[5, 6, 7, 8])
    assert settings_from_parameters(values, SCENARIO).problem.landmark_ids.tolist() == [5, 6, 7, 8]


@pytest.mark.parametrize('name, value', [
    ('rate_hz', 0.0), ('rate_hz', -1.0), ('rate_hz', float('inf')), ('mode', 'fast'),
    ('seed', -1), ('frame_id', ''), ('sensor_frame_id', ' '), ('motion_model', 'tank'),
    ('motion_model', 'unicycle'), ('observation_model', 'sonar'), ('start_mean', [0.0]),
    ('start_mean', [0.0, float('inf')]), ('initial_covariance', [1.0, 0.0, 0.0]),
    ('process_noise', [1.0, 2.0, 3.0, 4.0]), ('process_noise', [-1.0, 0.0, 0.0, 1.0]),
    ('measurement_noise', 0.0), ('measurement_noise', float('nan')),
    ('distance_noise_coeff', -0.5), ('landmark_positions', [1.0, 2.0, 3.0]),
    ('landmark_ids', [0, 0, 1]), ('landmark_ids', [0, 1]),
    # The planner's ranges (og_planner.core.models.problem), shared through the same conversion.
    ('landmark_ids', [-1, 1, 2]), ('landmark_ids', [2**32 + 5, 1, 2]),
    ('measurement_noise', 1e308), ('measurement_noise', 1e-300),
    ('distance_noise_coeff', 1e308), ('process_noise', [1e308, 0.0, 0.0, 1e308]),
    ('initial_covariance', [2e6, 0.0, 0.0, 1.0]), ('start_mean', [2e6, 0.0]),
    ('landmark_positions', [1e7, 0.0, 1.0, 1.0, 2.0, 2.0]),
    ('rate_hz', 1e6), ('frame_id', 'f' * 10_000), ('sensor_frame_id', 's' * 257),
    # Issue 17: the timed mode's parameters.
    ('control_rate', float('nan')), ('odom_rate', 0.0), ('range_rate', -1.0),
    ('bearing_rate', 2e3), ('clock_rate', 0.0), ('cmd_timeout', 0.0), ('cmd_timeout', 1e9),
    ('real_time_factor', 0.0), ('real_time_factor', 1e3), ('odom_twist_noise', [0.1]),
    ('odom_twist_noise', [-0.1, 0.0]), ('odom_twist_noise', [float('inf'), 0.0]),
    ('frame_prefix', 'robot 1/'), ('odom_frame_id', ''), ('publish_clock', 'yes'),
])
def test_bad_values_are_refused_naming_the_parameter(name, value):
    values = default_values()
    values[name] = value
    with pytest.raises(ProblemError) as info:
        settings_from_parameters(values, SCENARIO)
    # motion_model 'unicycle' with the scenario's 2-D start_mean: start_mean is named
    expected = 'start_mean' if (name, value) == ('motion_model', 'unicycle') else name
    assert str(info.value).startswith(expected), str(info.value)


def test_frame_prefix_and_timing():
    values = default_values()
    values.update(frame_prefix='r1/', rate_hz=40, cmd_timeout=0.25, odom_twist_noise=[0.0, 0.2])
    settings = settings_from_parameters(values, SCENARIO)
    assert (settings.frame_id, settings.odom_frame_id, settings.sensor_frame_id) == (
        'r1/map', 'r1/odom', 'r1/base_link')
    timing = settings.timing
    assert (timing.rate_hz, timing.cmd_timeout, timing.odom_twist_noise) == (40.0, 0.25,
                                                                             (0.0, 0.2))
    assert (timing.control_rate, timing.odom_rate, timing.range_rate, timing.bearing_rate) == (
        20.0, 50.0, 10.0, 5.0)
    values.update(frame_prefix='p' * 255)
    with pytest.raises(ProblemError, match='^frame_id'):
        settings_from_parameters(values, SCENARIO)


def test_refusals_quote_a_bounded_prefix():
    values = default_values()
    values.update(landmark_ids=list(range(300)), landmark_positions=[0.5] * 600)
    with pytest.raises(ProblemError) as info:
        settings_from_parameters(values, SCENARIO)
    assert str(info.value).startswith('landmark') and 'at most 200' in str(info.value)
    assert len(str(info.value)) < 400
    values = default_values()
    values['start_mean'] = [float('nan')] * 10**5
    with pytest.raises(ProblemError) as info:
        settings_from_parameters(values, SCENARIO)
    assert str(info.value).startswith('start_mean') and len(str(info.value)) < 400


def test_describe_problem_is_bounded():
    from sim_robot.settings import describe_problem
    values = default_values()
    values.update(landmark_ids=list(range(200)),
                  landmark_positions=[float(v) + 0.5 for v in range(400)])
    text = describe_problem(settings_from_parameters(values, SCENARIO).problem)
    assert '200 landmarks' in text and len(text) < 600


def test_obstacle_parameters_are_taken_as_given():
    from og_planner.ros.problem_parameters import OBSTACLE_PARAMETERS
    from sim_robot.settings import RESET_PARAMETERS
    assert not set(OBSTACLE_PARAMETERS) & set(RESET_PARAMETERS)  # no reset on a change
    values = default_values()
    assert settings_from_parameters(values, SCENARIO).problem.obstacles == ()
    # (0.5 m thick: no step of r_u = 0.8 can jump it, 0.8 < 0.5 + 2 * 0.2)
    values.update(obstacle_walls=[0.0, -2.0, 0.0, 2.0, 0.5], robot_radius=0.2)
    p = settings_from_parameters(values, SCENARIO).problem
    assert len(p.obstacles) == 1 and p.robot_radius == 0.2
    from sim_robot.settings import describe_problem
    assert describe_problem(p).endswith(', 1 obstacles (robot radius 0.2 m; collisions '
                                        'reported, not prevented)')
    # Refused naming the parameter: a start in collision, a bad wall.
    for change, name in (({'obstacle_discs': [-1.5, -0.5, 0.1]}, 'start_mean'),
                         ({'obstacle_walls': [0.0, 0.0, 0.0, 0.0, 0.1]}, 'obstacle_walls[0]')):
        with pytest.raises(ProblemError, match='^' + re.escape(name)):
            settings_from_parameters({**values, **change}, SCENARIO)


def test_collision_monitor_counts_entries_and_steps():
    from og_planner.core.models.obstacles import Disc, ObstacleMap
    from sim_robot.stepping import CollisionMonitor
    monitor = CollisionMonitor(ObstacleMap((Disc([0.0, 0.0], 1.0),), robot_radius=0.5))
    assert [monitor.update(x) for x in ([2.0, 0.0], [1.4, 0.0, 0.3], [0.0, 0.0], [3.0, 0.0],
                                        [0.5, 0.5])] == [False, True, False, False, True]
    assert (monitor.collisions, monitor.collision_steps) == (2, 3)
    assert monitor.in_collision and monitor.clearance == pytest.approx(0.5 ** 0.5 - 1.5)
    assert monitor.values()['collisions'] == '2'
    empty = CollisionMonitor(ObstacleMap())
    assert not empty.update([0.0, 0.0]) and empty.values() == {}
