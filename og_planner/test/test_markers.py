"""RViz markers of the diff-drive robot (issue 17): heading arrows, beacon ellipses, estimates.

The markers of a unicycle plan of ``diff_drive_range_bearing`` (an arrow per planned pose
along its heading, the 1-σ ellipses of the position block, the beacons' covariance
ellipses), the path's orientations, and the estimate's markers (ellipse, heading arrow and
±1σ arrows). Message contents only, no ROS graph.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip('visualization_msgs.msg')

from visualization_msgs.msg import Marker

from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning import plan_result
from og_planner.ros import markers


def _yaw(quaternion) -> float:
    assert quaternion.x == 0.0 and quaternion.y == 0.0
    return 2.0 * math.atan2(quaternion.z, quaternion.w)


def _angle_diff(a: float, b: float) -> float:
    return (a - b + math.pi) % (2 * math.pi) - math.pi


@pytest.fixture(scope='module')
def unicycle_plan():
    problem = load_scenario('diff_drive_range_bearing')
    result = plan_result.evaluate(problem, problem.initial_guess())
    return problem, result.states, result.evolution.P_post


def _by_ns(array):
    out = {}
    for m in array.markers[1:]:
        out.setdefault(m.ns, []).append(m)
    return out


def test_unicycle_plan_has_heading_arrows_and_beacon_ellipses(unicycle_plan):
    problem, states, P = unicycle_plan
    # A turning plan, so that the arrows' yaws are tested at several headings.
    states = states.copy()
    states[:, 2] = np.linspace(-3.0, 3.0, len(states))
    array = markers.plan_markers(states, P, problem.landmarks, problem.landmark_ids,
                                 problem.goal, problem.goal_radius, 'map',
                                 landmark_covariances=problem.landmark_covariances)
    by_ns = _by_ns(array)
    assert set(by_ns) == set(markers.NAMESPACES)
    K = problem.horizon
    arrows = by_ns['heading']
    assert [m.id for m in arrows] == list(range(K + 1))
    for t, m in enumerate(arrows):
        assert m.type == Marker.ARROW and m.action == Marker.ADD
        assert (m.pose.position.x, m.pose.position.y) == (states[t, 0], states[t, 1])
        assert _angle_diff(_yaw(m.pose.orientation), states[t, 2]) == pytest.approx(0.0,
                                                                                    abs=1e-12)
        assert m.scale.x > m.scale.y > 0 and m.scale.z > 0
    # The ellipses are the position block's, as for the single integrator.
    for t, m in enumerate(by_ns['covariance']):
        lam = np.linalg.eigvalsh(P[t, :2, :2])
        assert (m.scale.x, m.scale.y) == pytest.approx((2 * math.sqrt(lam[1]),
                                                        2 * math.sqrt(lam[0])), rel=1e-12)
    # Beacons known to sigma = 5 cm: discs of 1-sigma radius 5 cm, not the 25 cm disc.
    for m, lid in zip(by_ns['landmark_discs'], problem.landmark_ids):
        assert m.id == lid and m.type == Marker.CYLINDER
        assert (m.scale.x, m.scale.y) == pytest.approx((0.1, 0.1), rel=1e-12)
    # Without covariances: the plain discs.
    plain = _by_ns(markers.plan_markers(states, P, problem.landmarks, problem.landmark_ids,
                                        problem.goal, problem.goal_radius))
    assert all(m.scale.x == pytest.approx(0.5) for m in plain['landmark_discs'])


def test_anisotropic_beacon_ellipse_and_known_beacons_in_one_plan():
    states = np.zeros((2, 2))
    P = np.tile(np.eye(2), (2, 1, 1))
    covariances = np.array([np.diag([0.04, 0.01]), np.zeros((2, 2)),
                            [[0.02, 0.01], [0.01, 0.02]]])
    by_ns = _by_ns(markers.plan_markers(states, P, np.eye(3, 2), [5, 6, 7], [0.0, 0.0], 1.0,
                                        landmark_covariances=covariances, n_sigma=2.0))
    first, known, tilted = by_ns['landmark_discs']
    assert (first.scale.x, first.scale.y) == pytest.approx((0.8, 0.4))  # 2 sigma, diameters
    assert _yaw(first.pose.orientation) == pytest.approx(0.0, abs=1e-12)
    assert known.scale.x == known.scale.y == pytest.approx(0.5)  # known: the plain disc
    assert _yaw(tilted.pose.orientation) == pytest.approx(math.pi / 4, abs=1e-12)
    assert (tilted.scale.x, tilted.scale.y) == pytest.approx((4 * math.sqrt(0.03),
                                                              4 * math.sqrt(0.01)))
    assert 'heading' not in by_ns  # the single integrator has none


def test_path_poses_carry_the_planned_heading(unicycle_plan):
    problem, states, _ = unicycle_plan
    path = markers.plan_path(states, 'map')
    assert len(path.poses) == problem.horizon + 1
    for pose, x in zip(path.poses, states):
        assert _angle_diff(_yaw(pose.pose.orientation), x[2]) == pytest.approx(0.0, abs=1e-12)
    single = markers.plan_path(np.array([[0.0, 0.0], [1.0, 1.0]]))
    assert all(p.pose.orientation.w == 1.0 for p in single.poses)


def test_estimate_markers_show_the_heading_spread():
    mean = np.array([1.0, 2.0, 0.5])
    cov = np.diag([0.04, 0.01, 0.09])
    array = markers.estimate_markers(mean, cov, 'map', heading_index=2, n_sigma=1.0)
    (ellipse,) = [m for m in array.markers if m.ns == markers.NS_ESTIMATE_COVARIANCE]
    assert (ellipse.scale.x, ellipse.scale.y) == pytest.approx((0.4, 0.2))
    arrows = [m for m in array.markers if m.ns == markers.NS_ESTIMATE_HEADING]
    assert [m.id for m in arrows] == [0, 1, 2]
    yaws = [_yaw(m.pose.orientation) for m in arrows]
    assert yaws == pytest.approx([0.5, 0.5 - 0.3, 0.5 + 0.3], abs=1e-12)
    assert all((m.pose.position.x, m.pose.position.y) == (1.0, 2.0) for m in arrows)
    # A heading known to no better than pi: the pair points backwards (spread capped).
    wide = markers.estimate_markers(mean, np.diag([0.04, 0.01, 100.0]), heading_index=2)
    yaws = [_yaw(m.pose.orientation) for m in wide.markers if m.ns == 'estimate_heading']
    assert _angle_diff(yaws[1], yaws[2]) == pytest.approx(0.0, abs=1e-9)
    # No heading: the ellipse only.
    flat = markers.estimate_markers(mean[:2], cov[:2, :2])
    assert [m.ns for m in flat.markers] == [markers.NS_ESTIMATE_COVARIANCE]
