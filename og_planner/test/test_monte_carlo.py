"""Tests of :mod:`og_planner.core.evaluation.monte_carlo` (and the shared true system).

Reproducibility from the seed; one Monte-Carlo run against a hand-driven
RobotSimulator + BeliefEKF + LQGTracker loop (exactly equal), with and without the
Mahalanobis gate; the statistics against a
direct computation from the per-run arrays; the noise-free limit (empirical MSE -> 0, mean
EKF covariance = planned P+); consistency (mean NEES per step in the 99 % band) at noise
scaled by 0.01; a state on a landmark (range sensors measure, the EKF decides; a bearing
sensor does not measure); input validation.
"""
from __future__ import annotations

import numpy as np
import pytest

from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.estimation.ekf import BeliefEKF
from og_planner.core.execution.lqg import LQGTracker
from og_planner.core.planning.feedback import resolve_weight
from og_planner.core.estimation.consistency import mean_nees_band, nees
from og_planner.core.models.errors import ProblemError
from og_planner.core.planning.feedback import DEFAULT_LQR_CONTROL_WEIGHT, DEFAULT_LQR_STATE_WEIGHT
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo, simulate_run
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.execution.simulation import RobotBatch, RobotSimulator, standard_normals


def assert_same(actual, desired):
    """Assert equality to 1e-12: the same arithmetic, perhaps in another order."""
    np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-14)


def _scaled(name: str, scale: float) -> PlanningProblem:
    """Return the scenario with Sigma_x0, Sigma_w and sigma_nu multiplied by ``scale``."""
    base = load_scenario(name).validate()
    return base.copy(initial_covariance=(scale * base.initial_covariance).tolist(),
                     process_noise=(scale * base.process_noise).tolist(),
                     measurement_noise=scale * base.measurement_noise).validate()


def _plan(problem: PlanningProblem):
    ev = evaluate(problem, problem.initial_guess())
    return ev.states, ev.controls, ev.evolution.P_post


@pytest.fixture(scope='module')
def range_squared():
    problem = load_scenario('paper_range_squared').validate()
    return problem, _plan(problem)


def test_same_seed_same_numbers(range_squared):
    problem, (X, U, P) = range_squared
    a = monte_carlo(problem, X, U, P, MonteCarloSettings(runs=15, seed=4))
    b = monte_carlo(problem, X, U, P, MonteCarloSettings(runs=15, seed=4))
    for field in ('true_states', 'estimates', 'covariances', 'nees', 'mse', 'mean_P',
                  'mean_nees', 'mse_trace_band'):
        assert_same(getattr(a, field), getattr(b, field))
    c = monte_carlo(problem, X, U, P, MonteCarloSettings(runs=15, seed=5))
    assert not np.array_equal(a.true_states, c.true_states)
    # Run i is reset with seed + i: seed 5 replays runs 1..14 of seed 4.
    assert_same(a.true_states[1:], c.true_states[:-1])


def _by_hand(problem, X, U, P, seed, gate_probability=None):
    """RobotSimulator reset with ``seed``, BeliefEKF at the prior (gated or not), LQGTracker."""
    motion, obs = problem.motion(), problem.observation()
    sim = RobotSimulator(problem, seed=123)  # any seed: the reset reseeds
    x_true = [sim.reset(seed=seed)]
    ekf = BeliefEKF(motion, obs, X[0], P[0], problem.process_noise,
                    gate_probability=gate_probability)
    tracker = LQGTracker(motion, X, U,
                         resolve_weight(DEFAULT_LQR_STATE_WEIGHT, motion.n_x, 'w'),
                         resolve_weight(DEFAULT_LQR_CONTROL_WEIGHT, motion.n_u, 'w'),
                         problem.control_bound)
    means, covs, controls, gated = [ekf.x], [ekf.P], [], []
    for t in range(problem.horizon):
        u = tracker.control(t, ekf.x)
        step = sim.step(u)
        m = step.measurement
        rows, z = ekf.check_measurement(m.model, m.landmark_ids, m.values, m.variances)
        if ekf.step_with(u, z, rows).gated:
            gated.append(t + 1)
        x_true.append(step.state)
        means.append(ekf.x)
        covs.append(ekf.P)
        controls.append(u)
    return np.array(x_true), np.array(means), np.array(covs), np.array(controls), gated


def test_single_run_equals_hand_driven_loop(range_squared):
    """Run 0 = RobotSimulator reset with the seed, BeliefEKF at the prior, LQGTracker."""
    problem, (X, U, P) = range_squared
    seed = 11
    x_true, means, covs, controls, gated = _by_hand(problem, X, U, P, seed)
    assert gated == []
    mc = monte_carlo(problem, X, U, P, MonteCarloSettings(runs=1, seed=seed))
    assert mc.gate_probability is None
    assert_same(mc.true_states[0], x_true)
    assert_same(mc.estimates[0], means)
    assert_same(mc.covariances[0], covs)
    run = simulate_run(problem, X, U, P, seed=seed)
    assert_same(run.controls, controls)
    assert_same(run.estimates, means)
    assert_same(run.nees, [nees(x, m, c) for x, m, c in zip(x_true, means,
                                                                              covs)])


def test_gated_run_equals_hand_driven_gated_loop(range_squared):
    """With ``gate_probability`` the runs gate as the tracker does (predict-only steps)."""
    problem, (X, U, P) = range_squared
    seed, q = 3, 0.3  # a tight gate, so that steps are gated
    x_true, means, covs, controls, gated = _by_hand(problem, X, U, P, seed, q)
    assert gated, 'the gate must reject some measurement for this test to mean anything'
    mc = monte_carlo(problem, X, U, P,
                     MonteCarloSettings(runs=1, seed=seed,
                                        execution=ExecutionSettings(gate_probability=q)))
    assert mc.gate_probability == q
    assert_same(mc.true_states[0], x_true)
    assert_same(mc.estimates[0], means)
    assert_same(mc.covariances[0], covs)
    assert mc.not_updated_steps == len(gated)
    run = simulate_run(problem, X, U, P, ExecutionSettings(gate_probability=q), seed=seed)
    assert_same(run.controls, controls)
    assert_same(run.estimates, means)
    assert run.not_updated_steps == gated
    ungated = simulate_run(problem, X, U, P, seed=seed)
    assert not np.array_equal(ungated.estimates, means)
    with pytest.raises(ProblemError, match='gate_probability'):
        monte_carlo(problem, X, U, P,
                    MonteCarloSettings(runs=1, execution=ExecutionSettings(gate_probability=1.0)))
    with pytest.raises(ProblemError, match='gate_probability'):
        simulate_run(problem, X, U, P, ExecutionSettings(gate_probability='high'))


def test_statistics_match_direct_computation(range_squared):
    problem, (X, U, P) = range_squared
    mc = monte_carlo(problem, X, U, P, MonteCarloSettings(runs=30, seed=2))
    E = mc.true_states - mc.estimates
    N = mc.runs
    mse = np.array([E[:, t].T @ E[:, t] / N for t in range(problem.horizon + 1)])
    np.testing.assert_allclose(mc.mse, mse, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(mc.mse_trace, np.trace(mse, axis1=1, axis2=2), rtol=1e-12)
    cov = np.array([np.cov(E[:, t].T, ddof=1) for t in range(problem.horizon + 1)])
    np.testing.assert_allclose(mc.error_covariance, cov, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(mc.mean_P, mc.covariances.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(mc.mean_nees, mc.nees.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(mc.planned_trace, np.trace(P, axis1=1, axis2=2), rtol=1e-12)
    np.testing.assert_allclose(mc.ratio, mc.mse_trace / mc.planned_trace, rtol=1e-12)
    assert mc.sum_planned_trace == pytest.approx(np.trace(P[1:], axis1=1, axis2=2).sum())
    assert mc.sum_ratio == pytest.approx(mc.mse_trace[1:].sum() / mc.planned_trace[1:].sum())
    assert mc.nees_band == mean_nees_band(N, 2, 0.99)
    lo, hi = mc.mse_trace_band
    assert np.all(lo <= mc.mse_trace + 1e-15) and np.all(mc.mse_trace <= hi + 1e-15)
    assert mc.sum_mse_trace_band[0] <= mc.sum_mse_trace <= mc.sum_mse_trace_band[1]
    assert mc.used_runs == N and mc.diverged_runs == [] and mc.singular_steps == 0
    summary = mc.summary()
    assert summary['sum_mse_trace'] == mc.sum_mse_trace
    assert summary['nees_inside'] == [bool(v) for v in mc.nees_inside]


@pytest.mark.parametrize('name', ['paper_range_squared', 'paper_range'])
def test_noise_to_zero_limit(name):
    """Noise scaled to ~0: MSE -> 0 and the mean EKF covariance is the planned P+ (1e-9)."""
    problem = _scaled(name, 1e-20)
    X, U, P = _plan(problem)
    mc = monte_carlo(problem, X, U, P, MonteCarloSettings(runs=20, seed=0))
    assert np.all(mc.mse_trace < 1e-18)
    scale = np.abs(P).max(axis=(1, 2))[:, None, None]
    np.testing.assert_allclose(mc.mean_P / scale, P / scale, rtol=0, atol=1e-9)
    # And with the simulation's noise off (the sim node's simulate_noise: false): exact.
    base = load_scenario(name).validate()
    Xb, Ub, Pb = _plan(base)
    off = monte_carlo(base, Xb, Ub, Pb, MonteCarloSettings(runs=3, simulate_noise=False))
    assert np.all(off.mse_trace == 0.0)
    np.testing.assert_allclose(off.mean_P, Pb, rtol=0, atol=1e-12)
    np.testing.assert_allclose(off.estimates[0], Xb, rtol=0, atol=1e-12)


def test_consistent_at_small_noise():
    """Every noise x 0.01 (paper_range_squared): mean NEES per step inside the 99 % band.

    At the paper's full noise the EKF is not consistent (mean NEES about 5-9 instead of 2
    here): reported by og-report, not tested as a property.
    """
    problem = _scaled('paper_range_squared', 0.01)
    X, U, P = _plan(problem)
    mc = monte_carlo(problem, X, U, P, MonteCarloSettings(runs=200, seed=0))
    lo, hi = mc.nees_band
    assert (lo, hi) == mean_nees_band(200, 2, 0.99)
    assert np.all(mc.nees_inside), (mc.mean_nees, lo, hi)
    assert mc.sum_ratio == pytest.approx(1.0, abs=0.15)


def _through_landmark(kind: str):
    """Build a noise-free plan reaching landmark 0 of paper_range at t = 3 and staying there."""
    problem = load_scenario('paper_range').copy(observation_model=kind).validate()
    landmark = problem.landmarks[0]
    K = problem.horizon
    start = problem.start_mean
    U = np.tile((landmark - start) / 3.0, (K, 1))
    U[3:] = 0.0
    X = np.vstack([start + np.cumsum(np.vstack([np.zeros(2), U]), axis=0)])
    P = np.repeat(problem.initial_covariance[None], K + 1, axis=0)
    return problem, X, U, P


@pytest.mark.parametrize('kind', ['range', 'range_squared'])
def test_range_sensor_measures_on_a_landmark_and_the_ekf_decides(kind):
    """The sensor measures (h = 0 there); only the EKF's range Jacobian is undefined."""
    problem, X, U, P = _through_landmark(kind)
    K = problem.horizon
    sim = RobotSimulator(problem, simulate_noise=False)
    sim.reset(X[0])
    for u in U[:3]:
        result = sim.step(u)
    assert result.singularity is None
    assert result.measurement.values[0] == pytest.approx(0.0, abs=1e-12)
    run = simulate_run(problem, X, U, P, simulate_noise=False)
    np.testing.assert_allclose(run.true_states[3], problem.landmarks[0], atol=1e-12)
    assert run.singular_steps == []
    # range: x^- on the landmark, H undefined: predict-only; range-squared: H = 0 row, updated
    assert run.not_updated_steps == (list(range(3, K + 1)) if kind == 'range' else [])
    ekf = BeliefEKF(problem.motion(), problem.observation(), X[0], P[0], problem.process_noise)
    outcome = ekf.step_with(problem.landmarks[0] - X[0], result.measurement.values)
    assert outcome.applied == (kind == 'range_squared')
    if kind == 'range':
        assert 'landmark 0' in outcome.reason and 'Jacobian is undefined' in outcome.reason


def test_bearing_sensor_on_a_landmark_gives_no_measurement_counted():
    """The bearing of the landmark one sits on is undefined: no measurement, counted."""
    problem, X, U, P = _through_landmark('bearing')
    K = problem.horizon
    mc = monte_carlo(problem, X, U, P, MonteCarloSettings(runs=2, simulate_noise=False))
    assert mc.singular_steps == 2 * (K - 2)  # t = 3..K in both runs
    run = simulate_run(problem, X, U, P, simulate_noise=False)
    assert run.singular_steps == list(range(3, K + 1))
    sim = RobotSimulator(problem, simulate_noise=False)
    sim.reset(X[3])
    result = sim.step(np.zeros(2))
    assert result.measurement is None and result.singularity.landmark_id == 0
    assert 'bearing measurement is undefined' in str(result.singularity)


def test_bad_input_is_refused(range_squared):
    problem, (X, U, P) = range_squared
    with pytest.raises(ProblemError, match='runs'):
        monte_carlo(problem, X, U, P, MonteCarloSettings(runs=0))
    with pytest.raises(ProblemError, match='seed'):
        monte_carlo(problem, X, U, P, MonteCarloSettings(seed=-1))
    with pytest.raises(ProblemError, match='states'):
        monte_carlo(problem, X[:-1], U, P)
    with pytest.raises(ProblemError, match='planned_P'):
        monte_carlo(problem, X, U, P[:, :1])
    with pytest.raises(ProblemError, match='lqr_control_weight'):
        monte_carlo(problem, X, U, P,
                    MonteCarloSettings(execution=ExecutionSettings(
                        lqr_control_weight=[1.0, 2.0, 3.0])))


def test_progress_bar_goes_to_stderr(range_squared, capsys):
    problem, (X, U, P) = range_squared
    monte_carlo(problem, X, U, P, MonteCarloSettings(runs=3), progress=True, label='test bar')
    captured = capsys.readouterr()
    assert captured.out == ''
    assert 'test bar' in captured.err


def test_standard_normals_are_default_rngs_draws():
    """The vectorized seed-sequence hash gives numpy's own streams, seed by seed."""
    seeds = [0, 1, 2, 7, 99, 12345, 2 ** 31, 2 ** 32 - 1, 2 ** 32, 10 ** 12]
    draws = standard_normals(seeds, 13)
    for s, row in zip(seeds, draws):
        assert_same(row, np.random.default_rng(s).standard_normal(13))


@pytest.mark.parametrize('name', ['paper_range_squared', 'paper_range'])
def test_robot_batch_draws_what_the_simulator_draws(name):
    """Run i of a RobotBatch is RobotSimulator reset with seeds[i], step by step."""
    problem = load_scenario(name).validate()
    U = problem.initial_guess()
    seeds = [4, 0, 31]
    batch = RobotBatch(problem, seeds, problem.horizon)
    sims = [RobotSimulator(problem, seed=s) for s in seeds]
    assert_same(batch.state, [s.state for s in sims])
    for t in range(problem.horizon):
        X, Z, var, measured = batch.step(np.repeat(U[t][None], len(seeds), axis=0))
        steps = [s.step(U[t]) for s in sims]
        assert measured.all()
        assert_same(X, [r.state for r in steps])
        assert_same(Z, [r.measurement.values for r in steps])
        assert_same(var, [r.measurement.variances for r in steps])


def test_a_run_does_not_depend_on_the_number_of_runs_or_the_chunks(range_squared):
    """Run i is seeded seed + i: the same numbers in a Monte Carlo of 3 or 40 runs, any chunk."""
    problem, (X, U, P) = range_squared
    few = monte_carlo(problem, X, U, P, MonteCarloSettings(runs=3, seed=5, bootstrap=10))
    many = monte_carlo(problem, X, U, P, MonteCarloSettings(runs=40, seed=5, bootstrap=10,
                                                            chunk=7))
    one = monte_carlo(problem, X, U, P, MonteCarloSettings(runs=40, seed=5, bootstrap=10))
    for name in ('true_states', 'estimates', 'covariances', 'nees'):
        assert_same(getattr(many, name)[:3], getattr(few, name))
        assert_same(getattr(many, name), getattr(one, name))
    assert [v.success for v in many.verdicts] == [v.success for v in one.verdicts]
    assert many.sum_mse_trace == pytest.approx(one.sum_mse_trace, rel=1e-12)


def test_a_physically_impossible_measurement_aborts_the_run(range_squared, monkeypatch):
    """As the tracker refuses it (and then has no valid measurement): run 1 stops at step 2."""
    problem, (X, U, P) = range_squared
    step = RobotBatch.step

    def corrupt(self, controls, active=None):
        x, values, variances, measured = step(self, controls, active)
        if self.step_index == 3:
            values = values.copy()
            values[1, 0] = -100.0  # a negative range², far beyond 5 sigma
        return x, values, variances, measured

    monkeypatch.setattr(RobotBatch, 'step', corrupt)
    mc = monte_carlo(problem, X, U, P, MonteCarloSettings(runs=3, seed=2, bootstrap=10))
    assert mc.aborted_runs == [1] and mc.used_runs == 2
    assert not mc.verdicts[1].success
    assert mc.verdicts[1].reasons[0].startswith('aborted: no valid measurement of step 3')
    assert mc.verdicts[1].steps == 2
