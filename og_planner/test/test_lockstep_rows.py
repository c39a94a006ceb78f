"""The lockstep link's measurement checks on range + bearing rows (issue 17), without ROS.

A ``range_bearing`` measurement is found by (landmark id, kind): one without kinds is
``malformed``, a bearing outside [-pi, pi] is physically impossible whatever its noise, a
range is judged as a range; a valid one (any subset of rows, any order) is taken.
"""
from __future__ import annotations

import threading

import numpy as np

from og_planner.core.estimation.ekf import BeliefEKF
from og_planner.core.models.scenarios import load_scenario
from og_planner.tracker.lockstep import LockstepLink


def test_range_bearing_measurements_by_kind():
    problem = load_scenario('diff_drive_range_bearing').validate()
    obs = problem.observation()
    ekf = BeliefEKF(problem.motion(), obs, problem.start_mean, problem.initial_covariance,
                    problem.process_noise)
    u = problem.initial_guess()[0]
    x1 = problem.motion().f(problem.start_mean, u)
    h = obs.h(x1)
    ids, kinds = [2, 0, 2], ['bearing', 'range', 'range']
    good = [h[5], h[0], h[2]]
    inbox = [
        ([0, 1], [1.0, 1.0], None),  # no kinds: malformed
        ([0, 1], [1.0, 1.0], ['range', 'sonar']),  # unknown kind: malformed
        ([0, 0], [h[0], 4.5], ['range', 'bearing']),  # bearing outside [-pi, pi] by > 5 sigma
        ([1], [-2.0], ['range']),  # a negative range, far beyond 5 sigma
        (ids, good, kinds),
    ]
    rejections = []
    cond = threading.Condition()
    link = LockstepLink(cond, lambda t, values: deliver(t))

    def deliver(t):
        if inbox:
            lm, z, k = inbox.pop(0)
            rejections.extend(link.on_measurement(t + 1, 'range_bearing', lm, z,
                                                  [0.01] * len(z), k))

    link.start(ekf, problem.horizon)
    rows, z = link.exchange(0, u, timeout=5.0, period=0.001, interrupted=lambda: None)
    assert rows.tolist() == [5, 0, 2]
    np.testing.assert_array_equal(z, good)
    assert [r.kind for r in rejections] == ['malformed', 'malformed',
                                            'bearing outside [-pi, pi]', 'negative range']
    assert 'kinds' in str(rejections[0]) and 'kinds' in str(rejections[1])
