"""Many landmarks: the information-form Riccati update and plans with hundreds of beacons."""

import tracemalloc

import numpy as np
import pytest

from og_planner.core.models.scenarios import PAPER_SCENARIOS, load_scenario
from og_planner.core.models.errors import ProblemError
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.riccati import covariance_evolution, kalman_update, rollout


def _with_landmarks(L, K, seed=0):
    rng = np.random.default_rng(seed)
    lms = np.c_[rng.uniform(-1.5, 1.0, L), rng.uniform(-0.5, 2.5, L)]
    return load_scenario("paper_range_squared").copy(
        horizon=K, control_bound=0.8, landmarks=lms.tolist(), landmark_ids=list(range(L)),
        initial_controls=None)


def _cases():
    out = []
    for name in PAPER_SCENARIOS:
        p = load_scenario(name)
        out.append((name, p, p.initial_controls))
        out.append((f"{name}-planned", p, plan(p, PlanSettings("tlqg")).controls))
    u = load_scenario("paper_range").copy(
        motion_model="unicycle", observation_model="bearing", start_mean=[-1.5, -0.5, 1.4],
        initial_covariance=np.diag([0.25, 0.25, 0.01]).tolist(),
        process_noise=np.diag([0.1, 1.0, 0.01]).tolist(), initial_controls=None)
    out.append(("unicycle-bearing", u, u.initial_guess()))
    out.append(("30-landmarks", _with_landmarks(30, 20), None))
    return out


@pytest.mark.parametrize("name,problem,U", _cases(), ids=[c[0] for c in _cases()])
def test_information_form_equals_joseph_form(name, problem, U):
    """P^+, gains and S of the information form equal the Joseph form's to 1e-12."""
    U = problem.initial_guess() if U is None else U
    motion, obs = problem.motion(), problem.observation()
    X = rollout(motion, problem.start_mean, U)
    info = covariance_evolution(motion, obs, X, U, problem.initial_covariance,
                                problem.process_noise)
    jos = covariance_evolution(motion, obs, X, U, problem.initial_covariance,
                               problem.process_noise, form="joseph")
    scale = np.abs(jos.P_post).max()
    np.testing.assert_allclose(info.P_post, jos.P_post, rtol=0, atol=1e-12 * scale)
    np.testing.assert_array_equal(info.P_prior[1], jos.P_prior[1])
    for t in range(problem.horizon):
        np.testing.assert_allclose(info.gains[t], jos.gains[t], rtol=1e-10,
                                   atol=1e-12 * np.abs(jos.gains[t]).max())
        _, S, _ = kalman_update(info.P_prior[t + 1], info.H[t], info.R[t])
        np.testing.assert_allclose(info.S[t], S, rtol=1e-14, atol=1e-14)
    assert info.sum_trace == pytest.approx(jos.sum_trace, rel=1e-12)


def test_covariance_evolution_never_forms_the_innovation_matrices():
    """1000 landmarks: no m x m array (8 MB each) is allocated; the Joseph form needs them."""
    p = _with_landmarks(1000, 10)
    U = p.initial_guess()
    motion, obs = p.motion(), p.observation()
    X = rollout(motion, p.start_mean, U)
    tracemalloc.start()
    try:
        ev = covariance_evolution(motion, obs, X, U, p.initial_covariance, p.process_noise)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    m = 1000
    assert peak < m * m * 8 / 2, peak  # measured ~1.5 MB
    assert np.all(np.linalg.eigvalsh(ev.P_post) > 0)


def test_plan_with_200_landmarks():
    """K = 50 with 200 beacons converges, equals the Joseph-form cost, in little memory."""
    p = _with_landmarks(200, 50)
    tracemalloc.start()
    try:
        r = plan(p, PlanSettings("tlqg"))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert r.status == "converged", r.message
    assert peak < 8e6, peak  # the S matrices alone are 50 x 200 x 200 x 8 = 16 MB; measured 2.4
    motion, obs = p.motion(), p.observation()
    jos = covariance_evolution(motion, obs, r.states, r.controls, p.initial_covariance,
                               p.process_noise, form="joseph")
    assert r.objective_value == pytest.approx(jos.sum_trace, rel=1e-10)


def test_unknown_update_form_is_refused():
    p = load_scenario("paper_range")
    U = p.initial_controls
    X = rollout(p.motion(), p.start_mean, U)
    with pytest.raises(ProblemError, match="^form"):
        covariance_evolution(p.motion(), p.observation(), X, U, p.initial_covariance,
                             p.process_noise, form="kalman")
