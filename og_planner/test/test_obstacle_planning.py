"""Planning around obstacles: every objective keeps its planned beliefs clear of the walls."""
import dataclasses

import numpy as np
import pytest

from og_planner.core.models.obstacles import Disc, wall
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning.obstacle_constraints import ObstacleConstraints
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.plan_result import evaluate

#: The door: the wall at x = 2 is open for y in (1.5, 2.5).
WALLS = (wall([2.0, 0.0], [2.0, 1.5], 0.1), wall([2.0, 2.5], [2.0, 4.0], 0.1))
START, GOAL = np.array([0.7, 3.2]), np.array([3.3, 0.8])
WAYPOINTS = np.array([START, [1.5, 2.0], [2.5, 2.0], GOAL])


def through_the_door(K):
    """Return ``K + 1`` points along the waypoints, evenly spaced by arc length."""
    seg = np.linalg.norm(np.diff(WAYPOINTS, axis=0), axis=1)
    s = np.linspace(0.0, seg.sum(), K + 1)
    cum = np.r_[0.0, np.cumsum(seg)]
    return np.column_stack([np.interp(s, cum, WAYPOINTS[:, i]) for i in range(2)])


def room(motion="single_integrator", K=20, obstacles=WALLS + (Disc([1.0, 1.7], 0.25),)):
    """Return the 4 x 4 m room (3 range beacons) from START to GOAL, the guess through the door.

    The unicycle starts heading along the first leg, and its guess drives the same points.
    """
    pts = through_the_door(K)
    d = np.diff(pts, axis=0)
    if motion == "unicycle":
        heading = np.arctan2(d[:, 1], d[:, 0])
        U = np.column_stack([np.linalg.norm(d, axis=1), np.r_[np.diff(heading), 0.0]])
        start, n = np.r_[START, heading[0]], 3
    else:
        U, start, n = d, START, 2
    return PlanningProblem(
        start_mean=start, initial_covariance=np.diag([0.0025, 0.0025, 0.002][:n]),
        goal=GOAL, goal_radius=0.1, horizon=K, control_bound=1.2 if n == 3 else 0.5,
        control_weight=0.1 * np.eye(2), process_noise=0.0005 * np.eye(n),
        measurement_noise=0.01, motion_model=motion, observation_model="range",
        landmarks=np.array([[1.0, 1.0], [3.0, 3.0], [0.5, 2.0]]), distance_coeff=0.05,
        initial_controls=U, obstacles=tuple(obstacles), robot_radius=0.1,
        collision_probability=0.05).validate()


def _check(result, problem, feas_tol=1e-9):
    assert result.status == "converged", result.message
    funcs = ObstacleConstraints(problem)
    g = funcs.values(result.controls.reshape(-1))
    assert g.min() >= -feas_tol
    assert result.obstacle_margin == pytest.approx(g.min(), abs=1e-12)
    assert np.all(result.collision_bound <= problem.collision_probability + 1e-6)
    assert result.min_clearance > 0.0
    # through the door: where the path crosses x = 2 it is inside the opening
    X = result.states[:, :2]
    k = int(np.flatnonzero(np.diff(np.sign(X[:, 0] - 2.0)))[0])
    y = X[k, 1] + (X[k + 1, 1] - X[k, 1]) * (2.0 - X[k, 0]) / (X[k + 1, 0] - X[k, 0])
    assert 1.5 + problem.robot_radius < y < 2.5 - problem.robot_radius


@pytest.mark.parametrize("objective", ["tlqg", "lin_aware", "og", "sfim"])
def test_every_objective_plans_through_the_door(objective):
    # (the condition number of og/sfim does not converge on this room even without walls)
    p = room()
    measure = "trace_inv" if objective in ("og", "sfim") else None
    result = plan(p, PlanSettings(objective=objective, measure=measure))
    _check(result, p)
    d = result.to_dict()
    assert len(d["collision_bound"]) == p.horizon
    assert d["collision_probability"] == pytest.approx(0.05)


def test_the_unicycle_plans_through_the_door():
    p = room("unicycle", K=16)
    _check(plan(p, PlanSettings(objective="tlqg")), p)


def test_a_start_through_the_wall_is_repaired():
    # a guess down the first room and through the wall: not strictly feasible; the interior
    # point starts from its blend with the straight line (through the door here).  (SLSQP
    # alone cannot pull a path out of a wall: the linearizations of the steps inside it
    # contradict each other; the planner needs a start through the doors)
    corner = np.array([0.7, 0.8])
    U = np.vstack([np.tile((corner - START) / 10, (10, 1)), np.tile((GOAL - corner) / 10, (10, 1))])
    p = dataclasses.replace(room(), initial_controls=U)
    result = plan(p, PlanSettings(objective="tlqg"))
    assert "SLSQP" in result.message or "start moved into the interior" in result.message
    _check(result, p, feas_tol=1e-8)


@pytest.mark.parametrize("objective", ["tlqg", "lin_aware"])
def test_obstacles_that_are_never_active_change_nothing(objective):
    far = (Disc([20.0, 20.0], 0.5), wall([30.0, 0.0], [30.0, 4.0], 0.1))
    free = dataclasses.replace(room(obstacles=far), obstacles=())
    a = plan(free, PlanSettings(objective=objective))
    b = plan(room(obstacles=far), PlanSettings(objective=objective))
    assert a.status == b.status == "converged"
    np.testing.assert_allclose(b.controls, a.controls, atol=1e-6)
    assert a.collision_bound is None and "collision_bound" not in a.to_dict()
    assert b.obstacle_margin > 10.0


def test_evaluate_names_a_violated_obstacle_constraint():
    p = room(K=12)
    assert evaluate(p, p.initial_guess()).success
    corner = np.array([0.7, 0.8])
    U = np.vstack([np.tile((corner - START) / 6, (6, 1)), np.tile((GOAL - corner) / 6, (6, 1))])
    e = evaluate(p, U)
    assert not e.success and "obstacle chance constraint: obstacles[0]" in e.message
    assert e.constraint_violation > 0.1
    assert e.obstacle_margin == pytest.approx(-e.constraint_violation)
    assert e.collision_bound.max() > 0.5 and e.min_clearance < 0.0
