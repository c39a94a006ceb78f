"""Stage-wise Newton step (:mod:`og_planner.core.planning.stagewise`) against the dense one."""

import time
import tracemalloc

import numpy as np
import pytest

from og_planner.core.planning.objectives import PlanFunctions
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.ipm import DeadlineError, DenseNewtonSystem, ipm_minimize
from og_planner.core.planning.ball_constraints import BallConstraints
from og_planner.core.planning.stagewise import StagewiseNewtonSystem

SCENARIO_NAMES = ["paper_range_squared", "paper_range", "paper_range_low_noise"]


def _problems():
    """Return the three scenarios at K = 7 and 30, with distance-dependent noise and a weight."""
    out = []
    for name in SCENARIO_NAMES:
        p = load_scenario(name)
        out.append((name, p))
        out.append((f"{name}-K30", p.copy(horizon=30, control_bound=0.3, initial_controls=None)))
    p = load_scenario("paper_range")
    out.append(("range-dR-W", p.copy(distance_coeff=0.05, control_weight=[[0.3, 0.1], [0.1, 0.2]],
                                     horizon=12, initial_controls=None)))
    return out


@pytest.mark.parametrize("name,problem", _problems(), ids=[n for n, _ in _problems()])
def test_stagewise_step_equals_dense_step(name, problem):
    """Same Newton step to 1e-10 and the same inertia decision on random points/multipliers."""
    f = PlanFunctions(problem, "tlqg")
    bc = BallConstraints(f)
    rng = np.random.default_rng(7)
    scale = 1.7
    decisions = set()
    for _ in range(15):
        z = rng.uniform(-1.0, 1.0, f.n_vars) * (0.7 * problem.control_bound)
        lam = rng.uniform(0.0, 2.0, f.K + 1)
        sig = lam / np.abs(bc.cons(z))
        dense = DenseNewtonSystem(lambda x: f.hess(x) / scale, bc.jac, bc.hess)
        stage = StagewiseNewtonSystem(f, scale)
        for s in (dense, stage):
            s.linearize(z)
            s.assemble(lam, sig)
        v = rng.normal(size=f.K + 1)
        d = rng.normal(size=f.n_vars)
        np.testing.assert_allclose(stage.jac_t(v), dense.jac_t(v), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(stage.jac(d), dense.jac(d), rtol=1e-13, atol=1e-13)
        for delta in (0.0, 1e-3, 1e-1, 10.0):
            ok = dense.factor(delta)
            assert stage.factor(delta) == ok, delta
            decisions.add(ok)
            if ok:
                for rhs in (rng.normal(size=f.n_vars), -dense.jac_t(sig * bc.curv(d))):
                    x_dense, x_stage = dense.solve(rhs), stage.solve(rhs)
                    err = np.abs(x_stage - x_dense).max() / np.abs(x_dense).max()
                    assert err <= 1e-10, err
    assert True in decisions  # positive definite cases were solved


def test_inertia_decision_on_indefinite_systems():
    """Negative multipliers on the balls make the matrix indefinite: both reject it."""
    p = load_scenario("paper_range").copy(horizon=20, initial_controls=None)
    f = PlanFunctions(p, "tlqg")
    bc = BallConstraints(f)
    rng = np.random.default_rng(3)
    seen = set()
    for _ in range(30):
        z = rng.uniform(-0.5, 0.5, f.n_vars)
        lam = rng.uniform(-3.0, 1.0, f.K + 1)  # negative: -lam Hess c is negative definite
        sig = np.zeros(f.K + 1)
        dense = DenseNewtonSystem(f.hess, bc.jac, bc.hess)
        stage = StagewiseNewtonSystem(f, 1.0)
        for s in (dense, stage):
            s.linearize(z)
            s.assemble(lam, sig)
        for delta in (0.0, 1.0, 1e2, 1e4):
            ok = dense.factor(delta)
            assert stage.factor(delta) == ok
            seen.add(ok)
    assert seen == {True, False}


def _random_problems(n, seed=11):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        base = load_scenario(SCENARIO_NAMES[i % 3])
        K = int(rng.choice([7, 25, 40]))
        L = int(rng.integers(1, 4))
        lms = np.c_[rng.uniform(-1.5, 1.0, L), rng.uniform(-0.5, 2.5, L)]
        start = np.asarray(base.start_mean) + rng.normal(0.0, 0.2, 2)
        out.append(base.copy(horizon=K, landmarks=lms.tolist(), landmark_ids=list(range(L)),
                             start_mean=start.tolist(), control_bound=0.8 * 7 / K * 1.5,
                             initial_controls=None))
    return out


@pytest.mark.parametrize("idx", range(15))
def test_stagewise_solver_matches_dense_solver(idx):
    """The whole solver, structured against dense: objective within 1e-9 (or lower), KKT."""
    problems = [(n, load_scenario(n)) for n in SCENARIO_NAMES] + [
        (f"random-{i}", p) for i, p in enumerate(_random_problems(12))]
    name, p = problems[idx]
    a = plan(p, PlanSettings("tlqg", newton="stagewise"))
    b = plan(p, PlanSettings("tlqg", newton="dense"))
    # the same steps to round-off; on hard paths (many inertia corrections) round-off lets
    # the iterates part, so the check is: as good and as fast up to a factor 2
    if b.status != "converged":
        pytest.skip(f"{name}: the dense reference ends {b.status}")
    assert a.status == "converged", (name, a.message)
    assert a.constraint_violation <= 1e-9
    if "SLSQP" not in a.message:  # SLSQP's residual is its own relative measure
        assert a.kkt_residual <= 1e-6
    # 1e-9 when both end in the interior point; after a stall SLSQP finishes to its own
    # accuracy (random-10: the two differ by 4e-9)
    ipm_only = "SLSQP" not in a.message + b.message
    assert a.objective_value <= b.objective_value * (1 + (1e-9 if ipm_only else 1e-8)), name
    assert a.iterations <= 2 * b.iterations, (a.iterations, b.iterations)


def test_auto_takes_stagewise_for_long_horizons_and_plan_validates_newton():
    from og_planner.core.models.errors import ProblemError
    from og_planner.core.planning.optimizer import STAGEWISE_MIN_HORIZON

    p = load_scenario("paper_range_squared").copy(horizon=STAGEWISE_MIN_HORIZON + 1,
                                                  control_bound=0.8, initial_controls=None)
    calls = []
    orig = StagewiseNewtonSystem.factor

    def spy(self, delta):
        calls.append(delta)
        return orig(self, delta)

    StagewiseNewtonSystem.factor = spy
    try:
        r = plan(p, PlanSettings("tlqg"))
    finally:
        StagewiseNewtonSystem.factor = orig
    assert r.status == "converged" and calls
    with pytest.raises(ProblemError, match="^newton"):
        plan(p, PlanSettings("tlqg", newton="banded"))
    with pytest.raises(ProblemError, match="^newton"):
        plan(p, PlanSettings("og", newton="stagewise"))


def _long_problem(K):
    """Scenario 1's landmarks and noises, straight-line start, r_u = 0.8 (issue 13)."""
    return load_scenario("paper_range_squared").copy(horizon=K, control_bound=0.8,
                                                     initial_controls=None)


def test_newton_step_memory_is_linear_in_the_horizon():
    """K = 2000 (N = 4000): one interior-point iteration allocates far less than N^2 doubles."""
    K = 2000
    p = _long_problem(K)
    N = 2 * K
    tracemalloc.start()
    try:
        r = plan(p, PlanSettings("tlqg", max_iterations=1))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert r.status == "iteration_limit" and r.iterations == 1
    assert peak < N * N * 8 / 8, peak  # one N x N array is 128 MB; measured ~5 MB


def test_deadline_inside_the_recursions():
    p = _long_problem(200)
    f = PlanFunctions(p, "tlqg")
    bc = BallConstraints(f)
    z = bc.interior_start(p, p.initial_guess().reshape(-1))
    s = StagewiseNewtonSystem(f, 1.0, deadline=time.perf_counter() - 1.0)
    s.linearize(z)
    s.assemble(np.full(f.K + 1, 0.1), np.full(f.K + 1, 0.1))
    with pytest.raises(DeadlineError):
        s.factor(0.0)


def test_deadline_raised_mid_iteration_returns_the_feasible_iterate():
    """A Newton system that runs out of time in its 3rd factorization: time_limit, iterate kept."""
    p = load_scenario("paper_range")
    f = PlanFunctions(p, "tlqg")
    bc = BallConstraints(f)
    z0 = p.initial_controls.reshape(-1)

    class Late(DenseNewtonSystem):
        n = 0

        def linearize(self, z):
            Late.n += 1
            super().linearize(z)

        def factor(self, delta):
            if Late.n == 3:
                raise DeadlineError
            return super().factor(delta)

    res = ipm_minimize(f.fun, f.grad, bc.cons, bc.curv, Late(f.hess, bc.jac, bc.hess), z0)
    assert res.status == "time_limit" and res.iterations == 2
    assert bc.cons(res.z).min() > 0.0


def test_time_limit_holds_when_one_iteration_is_long():
    """K = 3000 with time_limit 0.05 s: stopped inside the first iterations (dense: > 10 s)."""
    p = _long_problem(3000)
    t0 = time.perf_counter()
    r = plan(p, PlanSettings("tlqg", time_limit=0.05))
    wall = time.perf_counter() - t0
    assert r.status == "time_limit", r.message
    assert np.all(np.isfinite(r.controls))
    assert wall < 5.0, wall  # generous: only catches a solve that ignores the limit


def test_progress_is_called_once_per_iteration_and_its_errors_propagate():
    p = load_scenario("paper_range")
    seen = []
    r = plan(p, PlanSettings("tlqg"), progress=seen.append)
    assert [s["iteration"] for s in seen] == list(range(r.iterations + 1))
    assert all(set(s) == {"iteration", "objective", "kkt_error", "elapsed"} for s in seen)
    assert seen[-1]["kkt_error"] == pytest.approx(r.kkt_residual)
    assert seen[0]["objective"] == pytest.approx(1.0)  # scaled by the start's value
    assert all(b["elapsed"] >= a["elapsed"] for a, b in zip(seen, seen[1:]))

    class CancelledError(Exception):
        pass

    def cancel(info):
        if info["iteration"] == 3:
            raise CancelledError

    with pytest.raises(CancelledError):
        plan(p, PlanSettings("tlqg"), progress=cancel)

    def bad(info):  # a ValueError is not swallowed as a "numerical failure"
        raise ValueError("from the callback")

    with pytest.raises(ValueError, match="from the callback"):
        plan(p, PlanSettings("tlqg"), progress=bad)
    with pytest.raises(ValueError, match="from the callback"):
        plan(p, PlanSettings("og"), progress=bad)
    slsqp = []
    r = plan(p, PlanSettings("og"), progress=slsqp.append)
    assert [s["iteration"] for s in slsqp] == list(range(1, len(slsqp) + 1)) and slsqp
    assert np.isnan(slsqp[0]["kkt_error"])


def test_lin_aware_evaluations_check_the_deadline():
    """lin_aware's forward pass (the slow part of its iterations) stops at the deadline."""
    p = _long_problem(200)
    f = PlanFunctions(p, "lin_aware")
    z = p.initial_guess().reshape(-1)
    with pytest.raises(DeadlineError):
        f.fun(z, time.perf_counter() - 1.0)
    assert np.isfinite(f.fun(z))
    with pytest.raises(DeadlineError):
        f.grad(z + 1e-3, time.perf_counter() - 1.0)
    r = plan(p, PlanSettings("lin_aware", time_limit=1e-3))
    assert r.status == "time_limit" and np.isfinite(r.objective_value)
