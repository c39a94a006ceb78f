"""Obstacle geometry and the problem's obstacle fields (core/models/obstacles.py)."""
import numpy as np
import pytest
from matplotlib.path import Path
from scipy.stats import norm

from og_planner.core.models.errors import ProblemError
from og_planner.core.models.obstacles import (
    ConvexPolygon,
    Disc,
    ObstacleMap,
    obstacle_from_dict,
    wall,
)
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.scenarios import load_scenario

PENTAGON = np.array([[0.0, 0.0], [2.0, -0.5], [3.0, 1.0], [1.5, 2.5], [-0.5, 1.5]])


def _boundary_distance(vertices, points, n=4000):
    """Distance of points to a dense sampling of the polygon's edges (the reference)."""
    V = np.asarray(vertices)
    s = np.linspace(0.0, 1.0, n)
    pts = np.concatenate([V[j] + s[:, None] * (V[(j + 1) % len(V)] - V[j]) for j in range(len(V))])
    d = np.linalg.norm(points[:, None, :] - pts[None], axis=-1)
    return d.min(axis=1)


def test_polygon_signed_distance_matches_a_sampled_boundary_and_matplotlib_inside():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-2.0, 4.0, size=(300, 2))
    poly = ConvexPolygon(PENTAGON)
    sd = poly.signed_distance(pts)
    inside = Path(PENTAGON).contains_points(pts)
    np.testing.assert_array_equal(sd < 0, inside)
    ref = _boundary_distance(PENTAGON, pts)
    np.testing.assert_allclose(np.abs(sd), ref, atol=2e-3)  # sampling step 1e-3 of ~2.5 m edges


def test_polygon_orientation_normals_and_offsets():
    cw = ConvexPolygon(PENTAGON[::-1])
    ccw = ConvexPolygon(PENTAGON)
    assert {tuple(v) for v in cw.vertices} == {tuple(v) for v in ccw.vertices}
    for poly in (cw, ccw):
        np.testing.assert_allclose(np.linalg.norm(poly.normals, axis=1), 1.0, rtol=1e-12)
        centroid = poly.vertices.mean(axis=0)
        assert np.all(poly.normals @ centroid < poly.offsets)  # interior side
        # each face's two ends lie on its line
        nxt = np.roll(poly.vertices, -1, axis=0)
        np.testing.assert_allclose(np.einsum("ji,ji->j", poly.normals, nxt), poly.offsets,
                                   atol=1e-12)
    np.testing.assert_allclose(cw.signed_distance(np.array([[5.0, 5.0]])),
                               ccw.signed_distance(np.array([[5.0, 5.0]])), rtol=1e-12)


@pytest.mark.parametrize("vertices, reason", [
    ([[0, 0], [1, 0]], "corners"),
    ([[0, 0], [1, 0], [2, 0], [1, 1]], "convex"),
    ([[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]], "convex"),
    ([[0, 0], [1, 0], [1, 0], [0, 1]], "repeated"),
    ([[0, 0], [1, np.nan], [0, 1]], "finite"),
])
def test_bad_polygons_are_refused_with_the_reason(vertices, reason):
    with pytest.raises(ProblemError, match=reason):
        ConvexPolygon(np.array(vertices, dtype=float))


def test_disc_and_wall():
    d = Disc([1.0, 2.0], 0.5)
    np.testing.assert_allclose(d.signed_distance(np.array([[1.0, 2.0], [4.0, 6.0]])),
                               [-0.5, 4.5], rtol=1e-12)
    w = wall([0.0, 0.0], [4.0, 0.0], 0.2)
    np.testing.assert_allclose(w.signed_distance(np.array([[2.0, 0.0], [2.0, 1.0], [5.0, 0.0]])),
                               [-0.1, 0.9, 1.0], rtol=1e-12)
    with pytest.raises(ProblemError, match="start != end"):
        wall([1.0, 1.0], [1.0, 1.0], 0.1)
    with pytest.raises(ProblemError, match="radius"):
        Disc([0.0, 0.0], -1.0)


def test_obstacle_dicts_round_trip_and_name_the_field():
    for d in ({"type": "disc", "center": [1.0, 1.0], "radius": 0.3},
              {"type": "polygon", "vertices": PENTAGON.tolist()}):
        o = obstacle_from_dict(d)
        again = obstacle_from_dict(o.to_dict())
        np.testing.assert_allclose(again.signed_distance(PENTAGON), o.signed_distance(PENTAGON),
                                   rtol=1e-12)
    w = obstacle_from_dict({"type": "wall", "start": [0, 0], "end": [0, 3], "thickness": 0.1})
    assert w.to_dict()["type"] == "polygon"
    with pytest.raises(ProblemError, match=r"obstacles\[2\]\.radius"):
        obstacle_from_dict({"type": "disc", "center": [0, 0], "radius": "x"}, "obstacles[2]")
    with pytest.raises(ProblemError, match=r"obstacles\[0\]\.type"):
        obstacle_from_dict({"type": "box"}, "obstacles[0]")
    with pytest.raises(ProblemError, match="unknown key"):
        obstacle_from_dict({"type": "disc", "center": [0, 0], "radius": 1, "height": 2})
    with pytest.raises(ProblemError, match="missing"):
        obstacle_from_dict({"type": "wall", "start": [0, 0], "end": [0, 3]})


def test_map_clearance_collision_and_risk_allocation():
    omap = ObstacleMap((Disc([0.0, 0.0], 1.0), ConvexPolygon(PENTAGON + 5.0)), 0.25, 0.1)
    assert omap.risk_per_obstacle == pytest.approx(0.05, rel=1e-12)
    assert omap.quantile == pytest.approx(norm.ppf(0.95), rel=1e-12)
    pts = np.array([[[1.2, 0.0], [1.3, 0.0]], [[6.0, 6.0], [20.0, 20.0]]])  # (2, 2, 2)
    assert omap.signed_distances(pts).shape == (2, 2, 2)
    np.testing.assert_array_equal(omap.in_collision(pts), [[True, False], [True, False]])
    np.testing.assert_allclose(omap.clearance(pts)[0], [-0.05, 0.05], atol=1e-12)
    centers, radii, owner = omap.discs
    normals, offsets, face_owner = omap.faces
    assert centers.shape == (1, 2) and radii.tolist() == [1.0] and owner.tolist() == [0]
    assert normals.shape == (5, 2) and face_owner.tolist() == [1] * 5
    empty = ObstacleMap()
    assert empty.empty and empty.quantile == 0.0
    assert np.all(np.isinf(empty.clearance(pts)))
    for bad in (0.0, 0.5, -0.1, float("nan")):
        with pytest.raises(ProblemError, match="collision_probability"):
            ObstacleMap((), 0.0, bad)


def test_problem_obstacle_fields_round_trip_and_validation():
    base = load_scenario("paper_range")
    assert "obstacles" not in base.to_dict()  # old outputs unchanged
    assert base.obstacle_map().empty
    d = base.to_dict()
    d.update(obstacles=[{"type": "disc", "center": [-0.5, 1.0], "radius": 0.2},
                        {"type": "wall", "start": [-3.0, 3.0], "end": [3.0, 3.0],
                         "thickness": 0.1}],
             robot_radius=0.1, collision_probability=0.02)
    p = PlanningProblem.from_dict(d).validate()
    assert len(p.obstacles) == 2 and isinstance(p.obstacles[1], ConvexPolygon)
    q = PlanningProblem.from_dict(p.to_dict()).validate()
    assert q.robot_radius == 0.1 and q.collision_probability == 0.02
    np.testing.assert_allclose(q.obstacle_map().clearance(np.zeros(2)),
                               p.obstacle_map().clearance(np.zeros(2)), rtol=1e-12)
    blocked = dict(d, obstacles=[{"type": "disc", "center": [-1.5, -0.5], "radius": 0.3}])
    with pytest.raises(ProblemError, match="start_mean.*in collision with obstacles"):
        PlanningProblem.from_dict(blocked).validate()
    at_goal = dict(d, obstacles=[{"type": "disc", "center": [-1.0, 2.2], "radius": 0.01}])
    with pytest.raises(ProblemError, match="goal.*in collision"):
        PlanningProblem.from_dict(at_goal).validate()
    with pytest.raises(ProblemError, match="obstacles"):
        PlanningProblem.from_dict(dict(d, obstacles={"type": "disc"}))
    with pytest.raises(ProblemError, match="robot_radius"):
        PlanningProblem.from_dict(dict(d, robot_radius=-1.0)).validate()
