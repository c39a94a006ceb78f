"""Tests of the execution verdict of :mod:`og_planner.core.estimation.consistency`.

The NIS window against its two-sided band, the gated fraction, the goal ball with the
planned confidence (against a brute-force minimum), and parameter validation naming fields.
"""
from __future__ import annotations

import numpy as np
import pytest

from og_planner.core.estimation.consistency import (
    ConsistencyMonitor,
    chi2_band,
    goal_ball_distance,
    within_sigma,
)
from og_planner.core.estimation.ekf import UpdateOutcome
from og_planner.core.models.errors import ProblemError


def _out(nis, dim=2, gated=False):
    return UpdateOutcome(not gated, gated, float(nis), dim, 9.2, np.zeros(dim), np.eye(dim))


def test_goal_ball_distance_is_the_minimum_over_the_ball():
    P = np.array([[0.04, 0.015], [0.015, 0.01]])
    x, g, r = np.array([0.7, -0.4]), np.array([0.0, 0.1]), 0.3
    a = np.linspace(0, 2 * np.pi, 200001)
    Y = g + r * np.c_[np.cos(a), np.sin(a)]
    D = x - Y
    brute = np.einsum('ij,jk,ik->i', D, np.linalg.inv(P), D).min()
    assert goal_ball_distance(x, P, g, r) == pytest.approx(brute, rel=1e-6)
    assert goal_ball_distance(g + [0.1, 0.1], P, g, r) == 0.0
    assert goal_ball_distance(x, -P, g, r) == float('inf')


def test_verdict_success_and_each_failure_reason():
    goal = np.array([1.0, 2.0])
    P = 0.01 * np.eye(2)
    ok = ConsistencyMonitor(window=3)
    for _ in range(7):
        ok.record(_out(2.0))
    v = ok.verdict(goal + 0.2, P, goal, 0.1)
    assert v.success and v.reasons == [] and v.windows == 5
    far = ok.verdict(goal + 0.5, P, goal, 0.1)
    assert not far.success and 'goal ball' in far.reasons[0]
    bad = ConsistencyMonitor(window=3)
    for _ in range(7):
        bad.record(_out(1e4))
    v = bad.verdict(goal, P, goal, 0.1)
    assert not v.success and 'NIS' in v.reasons[0] and v.inconsistent_windows == 5
    lo, hi = chi2_band(0.99, 6)
    assert bad.band == (lo, hi)
    gated = ConsistencyMonitor(window=3, max_gated_fraction=0.2)
    for k in range(10):
        gated.record(_out(2.0, gated=k < 3))
    v = gated.verdict(goal, P, goal, 0.1)
    assert gated.gated_fraction == pytest.approx(0.3)
    assert not v.success and 'gated' in v.reasons[0]
    short = ConsistencyMonitor(window=10)
    for _ in range(3):
        short.record(_out(1e4))
    assert 'NIS' in short.verdict(goal, P, goal, 0.1).reasons[0]  # one partial window


def test_within_sigma():
    P = np.diag([4.0, 1.0])
    assert within_sigma([5.9, 0.0], [0.0, 0.0], P)
    assert not within_sigma([6.1, 0.0], [0.0, 0.0], P)
    assert not within_sigma([np.nan, 0.0], [0.0, 0.0], P)


@pytest.mark.parametrize('field,value', [('window', 0), ('probability', 1.0),
                                         ('max_gated_fraction', 1.5),
                                         ('max_inconsistent_fraction', -0.1),
                                         ('tails', 'lower')])
def test_monitor_validation_names_the_field(field, value):
    with pytest.raises(ProblemError) as info:
        ConsistencyMonitor(**{field: value})
    assert info.value.field == field


def test_goal_check_uses_the_goal_covariance():
    goal = np.array([0.0, 0.0])
    mon = ConsistencyMonitor(window=2)
    for _ in range(4):
        mon.record(_out(2.0))
    x = np.array([0.6, 0.0])
    tight, loose = 0.001 * np.eye(2), 0.1 * np.eye(2)
    assert not mon.verdict(x, tight, goal, 0.1).success
    v = mon.verdict(x, tight, goal, 0.1, goal_covariance=loose)
    assert v.success and v.goal_mahalanobis == pytest.approx(0.5 / np.sqrt(0.1))


def test_upper_tail_only_ignores_a_nis_below_the_band():
    goal = np.zeros(2)
    both, upper = ConsistencyMonitor(window=3), ConsistencyMonitor(window=3, tails='upper')
    for _ in range(6):
        both.record(_out(0.0))
        upper.record(_out(0.0))
    assert 'NIS' in both.verdict(goal, np.eye(2), goal, 0.1).reasons[0]
    assert upper.verdict(goal, np.eye(2), goal, 0.1).success
    for _ in range(6):
        upper.record(_out(1e4))
    assert not upper.verdict(goal, np.eye(2), goal, 0.1).success
