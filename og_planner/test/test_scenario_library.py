"""The scenario library (issue 18): every problem feasible and planned, the generator, og-scenarios.

Every library problem is checked: it validates, its start and goal are clear of the
obstacles, its initial path is collision-free for the robot disc (the rolled-out states and
the segments between them, sampled, through :meth:`ObstacleMap.clearance`), within the
control bound and ends in the goal disc, and its T-LQG plan converges with a planned mean
that stays clear of the obstacles (the planner's chance constraints). The generator is
deterministic in its seed and gives valid problems for 20 seeds of every kind.
"""

import functools
import json
import re
import time
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import yaml

from og_planner import scenarios_cli
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.motion_model import Unicycle
from og_planner.core.models.obstacles import ObstacleMap
from og_planner.core.models.scenario_library import (
    GENERATED,
    KINDS,
    LIBRARY,
    MIN_BEACON_DISTANCE,
    MIN_PATH_CLEARANCE,
    generate,
    generator_options,
    initial_path_clearance,
    library_description,
    library_kind,
    library_text,
    load_library_problem,
    thinnest_obstacle,
    turn_drive_controls,
)
from og_planner.core.models.scenarios import SCENARIOS, load_scenario
from og_planner.core.planning.optimizer import PlanSettings, plan

#: Clearance [m] beyond the robot radius that every library path keeps (the narrowest
#: door leaves 0.2 m at its centre).
LIBRARY_CLEARANCE = 0.19
#: Samples per step of the independent path check below.
SAMPLES = 20
#: Sum over the library of K (the batched Monte Carlo costs about runs * K: 2000 runs of
#: K = 500 take about 12 s on this machine), and of K * L, kept moderate (docs/SCENARIOS.md).
MAX_SUM_K = 2600
MAX_SUM_KL = 5000


def _path_points(problem, controls):
    """States of the mean rollout and SAMPLES points on every segment between them."""
    X = problem.motion().rollout(problem.start_mean, controls)[:, :2]
    s = np.linspace(0.0, 1.0, SAMPLES + 1)
    return (X[:-1, None, :] + s[None, :, None] * (X[1:] - X[:-1])[:, None, :]).reshape(-1, 2)


def _check_feasible(problem, clearance):
    """Check the contract of a library or generated problem (the module docstring)."""
    problem.validate()
    omap = problem.obstacle_map()
    U = problem.initial_guess()
    assert U.shape == (problem.horizon, problem.motion().n_u)
    assert np.max(np.hypot(U[:, 0], U[:, 1])) <= 0.8 * problem.control_bound
    X = problem.motion().rollout(problem.start_mean, U)
    assert np.hypot(*(X[-1, :2] - problem.goal)) <= 0.5 * problem.goal_radius
    # no step can carry the robot over an obstacle between two steps (the constraints hold
    # at the steps only)
    assert problem.motion().max_step(problem.control_bound) < thinnest_obstacle(problem)
    pts = _path_points(problem, U)
    gaps = pts[:, None, :] - problem.landmarks[None]
    assert np.min(np.hypot(gaps[..., 0], gaps[..., 1])) >= MIN_BEACON_DISTANCE - 1e-9
    if not omap.empty:
        ends = np.array([problem.start_mean[:2], problem.goal])
        assert np.min(omap.clearance(ends)) >= clearance
        assert np.min(omap.clearance(X[:, :2])) >= clearance
        assert np.min(omap.clearance(pts)) >= clearance
        assert initial_path_clearance(problem) == pytest.approx(
            float(np.min(omap.clearance(pts))), abs=0.02)


# -- the library -------------------------------------------------------------------------------
def test_library_lists_exactly_the_shipped_files():
    files = sorted(p.name[:-5] for p in (resources.files("og_planner.core.models")
                                          / "scenario_library").iterdir()
                   if p.name.endswith(".yaml"))
    assert sorted(LIBRARY) == files
    assert len(set(LIBRARY)) == len(LIBRARY) >= 30
    assert not set(LIBRARY) & set(SCENARIOS)
    assert {library_kind(n) for n in LIBRARY} == set(KINDS)
    assert set(GENERATED) <= set(LIBRARY)
    assert len(GENERATED) < len(LIBRARY) / 2  # most are hand-designed


def test_library_covers_the_issue():
    problems = {n: load_library_problem(n) for n in LIBRARY}
    models = {(p.motion_model, p.observation_model) for p in problems.values()}
    assert {m for _, m in models} >= {"range", "range_squared", "range_bearing"}
    assert {m for m, _ in models} == {"single_integrator", "unicycle"}
    for n, p in problems.items():
        kind = library_kind(n)
        if kind == "long_horizon":
            assert p.motion_model == "single_integrator" and 200 <= p.horizon <= 500, n
        else:
            assert p.horizon <= 60, n
        if p.motion_model == "unicycle":
            assert 0.05 <= p.motion().dt <= 0.2, n
        if kind in ("room", "corridor"):
            assert len(p.obstacles) >= 2, n
        if kind == "diff_drive":
            assert p.motion_model == "unicycle", n
    beacon_counts = [p.landmarks.shape[0] for n, p in problems.items()
                     if library_kind(n) == "beacon_field"]
    assert min(beacon_counts) == 1 and max(beacon_counts) >= 9  # sparse and dense
    assert sum(p.horizon for p in problems.values()) <= MAX_SUM_K
    assert sum(p.horizon * p.landmarks.shape[0] for p in problems.values()) <= MAX_SUM_KL


@pytest.mark.parametrize("name", LIBRARY)
def test_library_problem_is_feasible(name):
    text = library_text(name)
    assert text.startswith("# ")  # what it tests, as the paper files do
    assert "Tests:" in text
    assert library_description(name)
    problem = load_scenario(name)  # one lookup: load_scenario takes library names
    assert problem.name == name
    _check_feasible(problem, LIBRARY_CLEARANCE)


@pytest.mark.parametrize("name", sorted(GENERATED))
def test_generated_library_problems_are_the_generator_output(name):
    kind, seed = GENERATED[name]
    expected = generate(kind, seed, name=name).to_dict()
    got = load_library_problem(name).to_dict()
    _assert_close(got, expected, name)


def _assert_close(got, expected, where):
    """Equal structure and strings, numbers equal to 1e-12 (the file stores repr floats)."""
    if isinstance(expected, dict):
        assert got.keys() == expected.keys(), where
        for key in expected:
            _assert_close(got[key], expected[key], f"{where}.{key}")
    elif isinstance(expected, list) and expected and isinstance(expected[0], dict):
        assert len(got) == len(expected), where
        for i, (g, e) in enumerate(zip(got, expected)):
            _assert_close(g, e, f"{where}[{i}]")
    elif isinstance(expected, (list, float, int)) and not isinstance(expected, bool):
        np.testing.assert_allclose(np.asarray(got, dtype=float),
                                   np.asarray(expected, dtype=float), atol=1e-12, err_msg=where)
    else:
        assert got == expected, where


@functools.lru_cache(maxsize=None)
def _tlqg(name):
    problem = load_library_problem(name)
    start = time.perf_counter()
    result = plan(problem, PlanSettings("tlqg"))
    return problem, result, time.perf_counter() - start


@pytest.mark.parametrize("name", LIBRARY)
def test_library_tlqg_plan_converges_clear_of_obstacles(name):
    problem, result, seconds = _tlqg(name)
    assert result.status == "converged", (name, result.message, seconds)
    assert np.hypot(*(result.states[-1, :2] - problem.goal)) <= problem.goal_radius + 1e-6
    assert np.max(np.hypot(*result.controls.T)) <= problem.control_bound * (1 + 1e-6)
    omap = problem.obstacle_map()
    if not omap.empty:
        # the planned mean, states and the segments between them
        assert np.min(omap.clearance(result.states[:, :2])) >= 0.0, name
        assert np.min(omap.clearance(_path_points(problem, result.controls))) >= 0.0, name
        assert result.obstacle_margin >= -1e-6


# -- the generator -----------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_generator_is_deterministic_in_the_seed(kind):
    a, b = generate(kind, 3).to_dict(), generate(kind, 3).to_dict()
    assert json.dumps(a) == json.dumps(b)  # the same draws, not merely close
    assert json.dumps(generate(kind, 4).to_dict()) != json.dumps(a)
    assert a["name"] == f"{kind}_seed3"


@pytest.mark.parametrize("kind", KINDS)
def test_generator_gives_valid_problems_for_20_seeds(kind):
    for seed in range(20):
        p = generate(kind, seed)
        _check_feasible(p, MIN_PATH_CLEARANCE - 1e-9)
        if kind in ("room", "corridor"):
            assert p.obstacles
        if kind == "diff_drive":
            assert p.motion_model == "unicycle"
        if kind == "long_horizon":
            assert 200 <= p.horizon <= 300


def test_generator_options():
    p = generate("room", 1, rooms=3, observation="range_squared", beacons=4, horizon=40)
    assert len(p.obstacles) == 3 + 2 * 3 and p.observation_model == "range_squared"
    assert p.landmarks.shape == (4, 2) and p.horizon == 40
    u = generate("corridor", 2, legs=3, motion="unicycle", dt=0.1)
    assert u.motion_model == "unicycle" and u.motion().dt == pytest.approx(0.1)
    assert len(u.obstacles) == 6
    assert generate("beacon_line", 0, cross=True, beacons=3).landmarks.shape == (3, 2)
    dense = generate("beacon_field", 0, density="dense", pillars=2)
    assert dense.landmarks.shape[0] >= 8 and len(dense.obstacles) == 2
    assert generate("long_horizon", 0, horizon=500).horizon == 500
    assert generate("diff_drive", 0, dt=0.05).motion().dt == pytest.approx(0.05)
    assert "rooms" in generator_options("room") and "rooms" not in generator_options("corridor")
    for seed in range(5):  # the unicycle through rooms and corridors, every observation
        for kind in ("room", "corridor"):
            for obs in ("range", "range_squared", "range_bearing"):
                _check_feasible(generate(kind, seed, motion="unicycle", observation=obs),
                                MIN_PATH_CLEARANCE - 1e-9)


@pytest.mark.parametrize("kind, seed, options, field", [
    ("castle", 0, {}, "kind"),
    ("room", -1, {}, "seed"),
    ("room", 0, {"legs": 2}, "legs"),
    ("room", 0, {"rooms": 4}, "rooms"),
    ("corridor", 0, {"width": "wide"}, "width"),
    ("beacon_field", 0, {"density": "medium"}, "density"),
    ("beacon_line", 0, {"cross": "maybe"}, "cross"),
    ("diff_drive", 0, {"dt": 0.5}, "dt"),
    ("beacon_field", 0, {"robot_radius": "big"}, "robot_radius"),
    ("diff_drive", 0, {"horizon": 30}, "horizon"),
    ("room", 0, {"observation": "sonar"}, "observation"),
    ("room", 0, {"motion": "legged"}, "motion"),
])
def test_generator_refuses_bad_input(kind, seed, options, field):
    with pytest.raises(ProblemError) as info:
        generate(kind, seed, **options)
    assert info.value.field == field


def test_generator_gives_up_after_bounded_retries():
    # a 0.8 m corridor leaves a 0.4 m robot no clearance: drawn again and again, then refused
    with pytest.raises(ProblemError, match="attempts"):
        generate("corridor", 0, width=0.8, robot_radius=0.4)


def test_turn_drive_controls_reach_every_waypoint():
    wps = [[1.0, 0.0], [1.0, 1.0], [-1.0, 1.5]]
    U = turn_drive_controls([0.0, 0.0, 0.3], wps, 0.1, 1.0, 1.5)
    assert np.all(np.abs(U[:, 0]) <= 1.0 + 1e-12) and np.all(np.abs(U[:, 1]) <= 1.5 + 1e-12)
    assert np.all((U[:, 0] == 0.0) | (U[:, 1] == 0.0))  # turn or drive, never both
    X = Unicycle(dt=0.1).rollout(np.array([0.0, 0.0, 0.3]), U)
    np.testing.assert_allclose(X[-1, :2], wps[-1], atol=1e-12)
    visited = [np.min(np.hypot(*(X[:, :2] - w).T)) for w in wps]
    np.testing.assert_allclose(visited, 0.0, atol=1e-12)


def test_thinnest_obstacle():
    problem = load_library_problem("beacon_field_pillars")  # discs of radius 0.25, r 0.15
    assert thinnest_obstacle(problem) == pytest.approx(0.5 + 0.3)
    rooms = load_library_problem("room_two_rooms")  # walls 0.1 m thick
    assert thinnest_obstacle(rooms) == pytest.approx(0.1 + 0.3)
    assert thinnest_obstacle(load_library_problem("beacon_line_two")) == np.inf
    with pytest.raises(ProblemError, match="attempts"):  # one step of 1.3 m over 0.4 m walls
        generate("room", 0, rooms=1, horizon=4)


def test_clearance_check_sees_a_path_through_a_wall():
    problem = load_library_problem("room_two_rooms")
    straight = problem.copy(initial_controls=None)  # the straight line cuts the inner wall
    assert initial_path_clearance(straight) < 0
    omap = ObstacleMap(problem.obstacles, problem.robot_radius)
    assert np.min(omap.clearance(_path_points(straight, straight.initial_guess()))) < 0


# -- og-scenarios ------------------------------------------------------------------------------
def test_cli_list_and_show(capsys):
    assert scenarios_cli.main(["list"]) == 0
    rows = capsys.readouterr().out.splitlines()
    assert [r.split()[0] for r in rows] == list(LIBRARY)
    assert all(r.split()[1] == library_kind(r.split()[0]) for r in rows)
    assert scenarios_cli.main(["list", "--kind", "corridor"]) == 0
    assert all(r.split()[1] == "corridor" for r in capsys.readouterr().out.splitlines())
    assert scenarios_cli.main(["show", "corridor_u_turn"]) == 0
    assert capsys.readouterr().out == library_text("corridor_u_turn")
    assert scenarios_cli.main(["show", "corridor_u_turn", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["name"] == "corridor_u_turn" and len(doc["obstacles"]) == 6


def test_cli_generate_round_trips(tmp_path, capsys):
    out = tmp_path / "sub" / "room.yaml"
    argv = ["generate", "--kind", "room", "--seed", "5", "--option", "rooms=2",
            "--output", str(out)]
    assert scenarios_cli.main(argv) == 0
    text = out.read_text()
    assert text.startswith("# Generated by: og-scenarios generate --kind room --seed 5")
    assert yaml.safe_load(text)["description"].startswith("Generated room (seed 5)")
    loaded = load_scenario(str(out))
    expected = generate("room", 5, rooms=2)
    np.testing.assert_allclose(loaded.initial_controls, expected.initial_controls, atol=1e-12)
    assert len(loaded.obstacles) == len(expected.obstacles) == 7
    assert scenarios_cli.main(["generate", "--kind", "diff_drive", "--seed", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["motion_model"] == "unicycle"


def _exit_code(argv):
    """``og-scenarios`` exit code (argparse's errors exit through SystemExit)."""
    try:
        return scenarios_cli.main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize("argv, needle", [
    (["show", "no_such_problem"], "scenario = 'no_such_problem'"),
    (["generate", "--kind", "castle", "--seed", "1"], "kind = 'castle'"),
    (["generate", "--kind", "room", "--seed", "1", "--option", "doors=2"], "doors = 2"),
    (["generate", "--kind", "room", "--seed", "1", "--option", "rooms"], "KEY=VALUE"),
    (["generate", "--kind", "room", "--seed", "1", "--option", "rooms=9"], "rooms = 9"),
    (["generate", "--kind", "room"], "--seed"),
    (["frobnicate"], "invalid choice"),
])
def test_cli_bad_input_is_one_line_and_exit_code_2(argv, needle, capsys):
    assert _exit_code(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("og-scenarios") and "error: " in err and needle in err
    assert err.count("\n") == 1


def test_cli_plot(tmp_path):
    out = tmp_path / "u.png"
    assert scenarios_cli.main(["plot", "room_one_door", "--plan", "--output", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert scenarios_cli.main(["plot", "room_two_rooms", "--output",
                               str(tmp_path / "no" / "dir.png")]) == 1


def test_setup_installs_the_library_to_share():
    setup = (Path(__file__).resolve().parents[1] / "setup.py").read_text()
    assert "'/scenarios'" in setup and "scenario_library/*.yaml" in setup
    assert "og-scenarios = og_planner.scenarios_cli:main" in setup


def test_docs_table_matches_the_library():
    doc = (Path(__file__).resolve().parents[2] / "docs" / "SCENARIOS.md").read_text()
    rows = {cells[1].strip("` "): cells for cells in
            (line.split("|") for line in doc.splitlines() if line.startswith("| `"))
            if cells[1].strip("` ") in LIBRARY}
    assert sorted(rows) == sorted(LIBRARY)
    for name, cells in rows.items():
        p = load_library_problem(name)
        assert cells[2].strip() == library_kind(name), name
        assert cells[4].strip() == p.observation_model, name
        assert int(cells[5]) == p.horizon and int(cells[6]) == p.landmarks.shape[0], name
        assert ("unicycle" in cells[3]) == (p.motion_model == "unicycle"), name


_TURN_DRIVE = re.compile(
    r"# Turn-drive initial path \(scenario_library.turn_drive_controls\): from (\[[^\]]*\])\n"
    r"# through (.*?); speed ([0-9.]+) m/s, turn rate ([0-9.]+) rad/s")


@pytest.mark.parametrize("name", [n for n in LIBRARY if n.startswith("diff_drive_")
                                  and n not in GENERATED])
def test_diff_drive_files_hold_the_turn_drive_path_their_comment_names(name):
    found = _TURN_DRIVE.search(library_text(name))
    assert found, name
    pose = json.loads(found.group(1))
    waypoints = json.loads("[" + found.group(2).replace("\n#", "") + "]")
    problem = load_library_problem(name)
    U = turn_drive_controls(pose, waypoints, problem.motion().dt, float(found.group(3)),
                            float(found.group(4)))
    np.testing.assert_allclose(problem.start_mean, pose, atol=1e-12)
    np.testing.assert_allclose(problem.initial_controls, U, atol=1e-12)
