"""The memory budget of a solve (:mod:`og_planner.planner.budget`) bounds the measured peak.

The peak is measured with :mod:`tracemalloc` (numpy reports its array allocations to it)
around one :func:`~og_planner.core.planning.optimizer.plan` / ``evaluate`` call, on a grid of
horizons, landmark counts and objectives (a few iterations each: every iteration
allocates the same arrays). A solver change that needs more memory than the estimate
fails here, before a node lets through requests that do not fit.
"""
from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from og_planner.core.planning import optimizer
from og_planner.planner.budget import BASE_BYTES, estimate_solve_bytes, format_bytes, solver_method
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning import plan_result


def _problem(horizon: int, landmarks: int, motion_model: str = 'single_integrator'):
    base = load_scenario('paper_range_squared')
    rng = np.random.default_rng(landmarks)
    extra = rng.uniform(-3.0, 3.0, size=(max(0, landmarks - 3), 2))
    points = np.vstack([base.landmarks, extra])[:landmarks]
    changes = dict(horizon=horizon, initial_controls=None, landmarks=points.tolist(),
                   landmark_ids=list(range(landmarks)))
    if motion_model == 'unicycle':
        changes.update(motion_model='unicycle', start_mean=[-1.5, -0.5, 0.0],
                       initial_covariance=(0.025 * np.eye(3)).tolist(),
                       process_noise=(0.01 * np.eye(3)).tolist(), control_bound=2.0,
                       motion_params={'dt': 0.5})
    return base.copy(**changes)


@pytest.mark.parametrize('objective, horizon, landmarks, motion_model', [
    ('tlqg', 7, 3, 'single_integrator'),
    ('tlqg', 120, 3, 'single_integrator'),
    ('tlqg', 240, 3, 'single_integrator'),
    ('tlqg', 40, 60, 'single_integrator'),
    ('og', 150, 3, 'single_integrator'),
    ('sfim', 60, 10, 'single_integrator'),
    ('lin_aware', 60, 3, 'single_integrator'),
    ('lin_aware', 30, 20, 'single_integrator'),
    ('tlqg', 40, 3, 'unicycle'),
    ('initial', 2000, 3, 'single_integrator'),
    ('initial', 100, 200, 'single_integrator'),
    ('tlqg', 600, 3, 'single_integrator'),  # stage-wise, no SLSQP fallback: O(K)
])
def test_estimate_bounds_the_measured_peak(objective, horizon, landmarks, motion_model):
    problem = _problem(horizon, landmarks, motion_model)
    motion = problem.motion()
    estimate = estimate_solve_bytes(horizon, landmarks, objective, state_dim=motion.n_x,
                                    control_dim=motion.n_u, motion_model=motion_model)
    guess = problem.initial_guess()
    tracemalloc.start()
    try:
        if objective == 'initial':
            plan_result.evaluate(problem, guess)
        else:
            optimizer.plan(problem, optimizer.PlanSettings(objective, max_iterations=3),
                           initial_controls=guess)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= estimate, (f'{objective} K = {horizon}, L = {landmarks}: measured '
                              f'{format_bytes(peak)} > estimated {format_bytes(estimate)}')


def test_estimate_grows_with_the_sizes_and_never_overflows():
    small = estimate_solve_bytes(7, 3, 'tlqg')
    assert BASE_BYTES < small < 64 * 2**20
    assert estimate_solve_bytes(1000, 3, 'tlqg') > estimate_solve_bytes(100, 3, 'tlqg')
    assert estimate_solve_bytes(100, 200, 'tlqg') > estimate_solve_bytes(100, 3, 'tlqg')
    assert estimate_solve_bytes(100, 3, 'lin_aware') > estimate_solve_bytes(100, 3, 'tlqg')
    assert estimate_solve_bytes(100, 3, 'initial') < estimate_solve_bytes(100, 3, 'tlqg')
    # The request sizes that made MemoryError ("14.6 TiB" at K = 10^6) are plain numbers.
    huge = estimate_solve_bytes(10**6, 200, 'tlqg')
    assert isinstance(huge, int) and huge > 10**11  # far above the node's 2 GiB default
    assert isinstance(estimate_solve_bytes(2**40, 2**20, 'lin_aware'), int)


def test_solver_method_and_refusals():
    assert solver_method('tlqg', 'single_integrator') == 'ipm'  # K <= 24: dense step
    assert solver_method('tlqg', 'single_integrator', 25) == 'stagewise'
    # The stage-wise step is O(K): K = 3000 fits where the dense step needed 4.6 GB.
    assert estimate_solve_bytes(3000, 3, 'tlqg') < 64 * 2**20
    assert estimate_solve_bytes(3000, 3, 'tlqg', method='ipm') > 2**32
    assert solver_method('lin_aware', 'single_integrator') == 'ipm'
    assert solver_method('tlqg', 'unicycle') == 'slsqp'
    assert solver_method('og', 'single_integrator') == 'slsqp'
    assert solver_method('initial', 'unicycle') == 'none'
    with pytest.raises(ValueError, match='method'):
        estimate_solve_bytes(7, 3, 'tlqg', method='newton')
    with pytest.raises(ValueError, match='negative'):
        estimate_solve_bytes(-1, 3, 'tlqg')
    assert format_bytes(2.5e9) == '2.5 GB' and format_bytes(12) == '12 B'


@pytest.mark.parametrize('objective, horizon, discs', [
    ('tlqg', 60, 30),       # the door room's 3 obstacles + 30 discs along its top
    ('lin_aware', 40, 0),
])
def test_estimate_bounds_the_measured_peak_with_obstacles(objective, horizon, discs):
    from test_obstacle_planning import WALLS, room
    from og_planner.core.models.obstacles import Disc
    obstacles = WALLS + (Disc([1.0, 1.7], 0.25),) + tuple(
        Disc([3.7 - 0.05 * i, 3.7], 0.2) for i in range(discs))
    problem = room(K=horizon, obstacles=obstacles)
    estimate = estimate_solve_bytes(horizon, 3, objective, obstacles=len(obstacles))
    assert estimate > estimate_solve_bytes(horizon, 3, objective)
    tracemalloc.start()
    try:
        optimizer.plan(problem, optimizer.PlanSettings(objective, max_iterations=3))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= estimate, (f'{objective} K = {horizon}, M = {len(obstacles)}: measured '
                              f'{format_bytes(peak)} > estimated {format_bytes(estimate)}')
    # A huge room is refused before it is solved: K = 10000 with 500 obstacles.
    assert estimate_solve_bytes(10000, 3, objective, obstacles=500) > 2**40
    assert estimate_solve_bytes(10000, 3, 'initial', obstacles=500) == \
        estimate_solve_bytes(10000, 3, 'initial')
