"""PlanningProblem: validation, (de)serialisation and the paper's Section V scenario data.

Each bad-input case names its field.
"""

import json

import numpy as np
import pytest

from og_planner.core.models.scenarios import (
    PAPER_SCENARIOS,
    SCENARIOS,
    list_scenarios,
    load_problem_file,
    load_scenario,
)
from og_planner.core.models.problem import (
    PlanningProblem,
    controls_from_path,
    straight_line_controls,
)
from og_planner.core.models.errors import ProblemError


def _base(**changes):
    d = load_scenario("paper_range_squared").to_dict()
    d.update(changes)
    return d


BAD_CASES = [
    ("initial_covariance", {"initial_covariance": [[np.nan, 0.0], [0.0, 1.0]]}, "finite"),
    ("initial_covariance", {"initial_covariance": [[1.0, 0.5], [0.0, 1.0]]}, "symmetric"),
    ("initial_covariance", {"initial_covariance": [[1.0, 2.0], [2.0, 1.0]]},
     "positive semi-definite"),
    ("initial_covariance", {"initial_covariance": [[1.0, 0.0, 0.0]]}, "shape"),
    ("process_noise", {"process_noise": [[np.inf, 0.0], [0.0, 1.0]]}, "finite"),
    ("process_noise", {"process_noise": [[0.1, 0.2], [0.0, 0.1]]}, "symmetric"),
    ("process_noise", {"process_noise": [[-0.1, 0.0], [0.0, 0.1]]}, "positive semi-definite"),
    ("control_weight", {"control_weight": [[-1.0, 0.0], [0.0, 0.0]]}, "positive semi-definite"),
    ("horizon", {"horizon": 0}, ">= 1"),
    ("horizon", {"horizon": 2.5}, "integer"),
    ("control_bound", {"control_bound": 0.0}, "> 0"),
    ("control_bound", {"control_bound": -0.8}, "> 0"),
    ("goal_radius", {"goal_radius": 0.0}, "> 0"),
    ("measurement_noise", {"measurement_noise": 0.0}, "> 0"),
    ("measurement_noise", {"measurement_noise": float("nan")}, "finite"),
    ("goal", {"goal": [100.0, 100.0]}, "unreachable"),
    ("goal", {"goal": [1.0, 2.0, 3.0]}, "position"),
    ("landmarks", {"landmarks": [], "landmark_ids": []}, "no landmarks"),
    ("landmarks", {"landmarks": [[0.0, np.nan]], "landmark_ids": [0]}, "finite"),
    ("motion_model", {"motion_model": "car"}, "unknown"),
    ("observation_model", {"observation_model": "sonar"}, "unknown"),
    ("start_mean", {"start_mean": [0.0, 0.0, 0.0]}, "shape"),
    ("start_mean", {"start_mean": [np.nan, 0.0]}, "finite"),
    ("initial_controls", {"initial_controls": [[0.0, 0.0]]}, "shape"),
    ("distance_coeff", {"distance_coeff": -1.0}, ">= 0"),
    ("landmark_ids", {"landmark_ids": [0, 0, 1]}, "unique"),
    # Ranges (module docstring): refused before use, so nothing that passes overflows.
    ("horizon", {"horizon": 10_001}, "<= 10000"),
    ("horizon", {"horizon": 2**62}, "<= 10000"),
    ("landmark_ids", {"landmark_ids": [-1, 1, 2]}, "[0, 2147483647]"),
    ("landmark_ids", {"landmark_ids": [2**32 + 5, 1, 2]}, "[0, 2147483647]"),
    ("landmark_ids", {"landmark_ids": [2**31, 1, 2]}, "[0, 2147483647]"),
    ("landmarks", {"landmarks": [[float(i), 0.0] for i in range(201)],
                   "landmark_ids": list(range(201))}, "at most 200"),
    ("landmarks", {"landmarks": [[2e6, 0.0], [1.0, 1.0], [2.0, 2.0]]}, "within +-1e+06"),
    ("process_noise", {"process_noise": [[1e308, 0.0], [0.0, 1e308]]}, "within +-1e+06"),
    ("initial_covariance", {"initial_covariance": [[2e6, 0.0], [0.0, 1.0]]}, "within +-1e+06"),
    ("control_weight", {"control_weight": [[2e6, 0.0], [0.0, 0.0]]}, "within +-1e+06"),
    ("measurement_noise", {"measurement_noise": 1e308}, "[1e-30, 1e+06]"),
    ("measurement_noise", {"measurement_noise": 1e-300}, "[1e-30, 1e+06]"),
    ("distance_coeff", {"distance_coeff": 1e308}, "[0, 1e+06]"),
    ("control_bound", {"control_bound": 2e6}, "(0, 1e+06]"),
    ("goal_radius", {"goal_radius": 2e6}, "(0, 1e+06]"),
    ("start_mean", {"start_mean": [2e6, 0.0]}, "within +-1e+06"),
    ("goal", {"goal": [0.0, 1e300]}, "within +-1e+06"),
    ("initial_controls", {"initial_controls": [[1e7, 0.0]] * 7}, "within +-1e+06"),
    ("name", {"name": "n" * 257}, "at most 256"),
]


@pytest.mark.parametrize("field,changes,reason", BAD_CASES,
                         ids=[f"{c[0]}-{c[2]}" for c in BAD_CASES])
def test_bad_input_raises_problem_error_naming_field(field, changes, reason):
    with pytest.raises(ProblemError) as info:
        PlanningProblem.from_dict(_base(**changes)).validate()
    msg = str(info.value)
    assert msg.startswith(f"{field} = "), msg
    assert reason in msg, msg
    assert info.value.field == field
    assert "\n" not in msg


def test_from_dict_rejects_unknown_and_missing_fields():
    with pytest.raises(ProblemError, match="^colour = "):
        PlanningProblem.from_dict(_base(colour="red"))
    d = _base()
    del d["goal"]
    with pytest.raises(ProblemError, match="^goal = <missing>"):
        PlanningProblem.from_dict(d)
    with pytest.raises(ProblemError, match="^start_mean = "):
        PlanningProblem.from_dict(_base(start_mean="abc"))


def test_unreachable_goal_uses_K_ru_plus_rg():
    # distance from (-1.5,-0.5) to goal; exactly reachable limit passes
    d = _base(goal=[-1.5 + 7 * 0.8 + 0.1, -0.5], initial_controls=None)
    PlanningProblem.from_dict(d).validate()
    d = _base(goal=[-1.5 + 7 * 0.8 + 0.1 + 1e-6, -0.5], initial_controls=None)
    with pytest.raises(ProblemError, match="^goal = .*unreachable"):
        PlanningProblem.from_dict(d).validate()


def test_roundtrip_to_dict_json():
    for name in SCENARIOS:
        p = load_scenario(name)
        text = json.dumps(p.to_dict())
        q = PlanningProblem.from_dict(json.loads(text)).validate()
        assert q.to_dict() == p.to_dict()


def test_matrix_shorthands():
    p = PlanningProblem.from_dict(_base(initial_covariance=0.25, process_noise=[0.1, 1.0],
                                        control_weight=0))
    np.testing.assert_array_equal(p.initial_covariance, 0.25 * np.eye(2))
    np.testing.assert_array_equal(p.process_noise, np.diag([0.1, 1.0]))
    np.testing.assert_array_equal(p.control_weight, np.zeros((2, 2)))


def test_paper_scenarios_exact_values():
    assert list_scenarios() == list(SCENARIOS)
    assert SCENARIOS[:3] == PAPER_SCENARIOS
    common = dict(horizon=7, control_bound=0.8, goal_radius=0.1)
    expected = {
        "paper_range_squared": ("range_squared", [[0.2, 0], [0.5, 0.3], [2, 1]],
                                [[0.025, 0.002], [0.002, 0.025]], [[0.3, 0], [0, 0.1]], 0.1),
        "paper_range": ("range", [[0.2, 0], [0.6, 0.3]], [[0.25, 0], [0, 0.25]], [[0.1, 0], [0, 1]],
                        0.015),
        "paper_range_low_noise": ("range", [[0, 1], [0.5, 0.5], [0.1, 1.4]], [[0.02, 0], [0, 0.02]],
                                  [[0.1, 0], [0, 0.1]], 0.0001),
    }
    for name, (kind, lm, S0, Sw, snu) in expected.items():
        p = load_scenario(name)
        assert p.motion_model == "single_integrator" and p.observation_model == kind
        for k, v in common.items():
            assert getattr(p, k) == v
        np.testing.assert_array_equal(p.goal, [-1.0, 2.25])
        np.testing.assert_array_equal(p.start_mean, [-1.5, -0.5])
        np.testing.assert_array_equal(p.control_weight, np.zeros((2, 2)))
        np.testing.assert_array_equal(p.landmarks, lm)
        np.testing.assert_array_equal(p.initial_covariance, S0)
        np.testing.assert_array_equal(p.process_noise, Sw)
        assert p.measurement_noise == snu
        # initial path: 2, 3, 2 steps through the printed waypoints
        X = p.start_mean + np.vstack([[0, 0], np.cumsum(p.initial_controls, axis=0)])
        np.testing.assert_allclose(X[[0, 2, 5, 7]], [[-1.5, -0.5], [-1.4, 0.21], [-1.1, 1.369],
                                                     [-1, 2.25]], atol=1e-14)
        steps = np.linalg.norm(p.initial_controls, axis=1)
        np.testing.assert_allclose(steps, [0.3585, 0.3585, 0.399, 0.399, 0.399, 0.4434, 0.4434],
                                   atol=5e-4)
        assert steps.max() <= 0.8


def test_load_problem_file_yaml_and_json(tmp_path):
    p = load_scenario("paper_range")
    f = tmp_path / "p.json"
    f.write_text(json.dumps(p.to_dict()))
    assert load_scenario(str(f)).to_dict() == p.to_dict()
    g = tmp_path / "bad.yaml"
    g.write_text("horizon: [1, 2\n")
    with pytest.raises(ProblemError, match="^problem_file = "):
        load_problem_file(g)
    with pytest.raises(ProblemError, match="^scenario = 'nope'"):
        load_scenario("nope")
    with pytest.raises(ProblemError, match="^problem_file = "):
        load_problem_file(tmp_path / "missing.yaml")


def test_straight_line_and_path_helpers():
    p = load_scenario("paper_range").copy(initial_controls=None)
    U = straight_line_controls(p)
    np.testing.assert_allclose(p.start_mean + U.sum(axis=0), p.goal, atol=1e-14)
    q = p.copy(motion_model="unicycle", start_mean=[-1.5, -0.5, 0.0],
               initial_covariance=np.eye(3).tolist(), process_noise=np.eye(3).tolist())
    Uq = straight_line_controls(q)
    X = q.motion().rollout(q.start_mean, Uq)
    np.testing.assert_allclose(X[-1, :2], q.goal, atol=1e-12)
    with pytest.raises(ProblemError, match="initial_waypoints.waypoints"):
        controls_from_path([[0, 0], [1, 1]], [1, 1])


def test_waypoints_are_initial_waypoints_and_the_old_key_warns():
    base = load_scenario("paper_range").to_dict()
    base.pop("initial_controls")
    path = {"waypoints": [[-1.5, -0.5], [0.0, 1.0], [1.5, -0.5]],
            "steps_per_segment": [3, 4]}
    new = PlanningProblem.from_dict({**base, "initial_waypoints": path})
    np.testing.assert_allclose(new.initial_controls,
                               controls_from_path(path["waypoints"], path["steps_per_segment"]),
                               rtol=1e-12, atol=0.0)
    with pytest.warns(DeprecationWarning, match="initial_waypoints"):
        old = PlanningProblem.from_dict({**base, "initial_path": path})
    np.testing.assert_allclose(old.initial_controls, new.initial_controls, rtol=1e-12, atol=0.0)
    with pytest.raises(ProblemError, match="^initial_path = .*initial_waypoints only"):
        PlanningProblem.from_dict({**base, "initial_path": path, "initial_waypoints": path})
    with pytest.raises(ProblemError, match="^initial_waypoints = .*not both"):
        PlanningProblem.from_dict({**base, "initial_waypoints": path,
                                   "initial_controls": new.initial_controls.tolist()})


def test_bounds_are_inclusive_and_the_paper_scenarios_pass():
    from og_planner.core.models import problem as core_problem
    ok = PlanningProblem.from_dict(_base(
        measurement_noise=core_problem.MAX_VARIANCE, distance_coeff=core_problem.MAX_VARIANCE,
        landmark_ids=[0, 1, core_problem.MAX_LANDMARK_ID],
        process_noise=[[core_problem.MAX_VARIANCE, 0.0], [0.0, 0.0]],
        initial_controls=None, horizon=core_problem.MAX_HORIZON))
    ok.validate()
    PlanningProblem.from_dict(_base(measurement_noise=core_problem.MIN_MEASUREMENT_NOISE)).validate()
    for name in SCENARIOS:
        load_scenario(name).validate()


def test_messages_quote_a_bounded_prefix_of_huge_values():
    from og_planner.core.models.errors import MAX_MESSAGE_CHARS, format_value, shorten
    huge = np.full((1000, 1000), np.nan)
    with pytest.raises(ProblemError) as info:
        PlanningProblem.from_dict(_base(initial_controls=huge)).validate()
    assert info.value.field == "initial_controls" and len(str(info.value)) < 400
    with pytest.raises(ProblemError) as info:
        PlanningProblem.from_dict(_base(motion_model="m" * 10**6)).validate()
    assert len(str(info.value)) < 400
    assert len(format_value(list(range(10**5)))) <= 120
    assert format_value([0.1, 0.0, 0.1]) == "[0.1, 0.0, 0.1]"
    assert format_value(np.full(1000,
                                np.nan)) == "[nan, nan, nan, ..., nan, nan, nan] (shape (1000,))"
    assert format_value(np.float64(-1.0)) == "-1.0" and len(format_value("s" * 10**7)) == 120
    assert len(shorten("x" * 10**6)) == MAX_MESSAGE_CHARS and shorten("a\nb") == "a b"
