"""The Monte Carlo against the per-run reference loop, run by run and step by step (issue 21).

:func:`per_run_reference.reference_run` is the per-run closed loop of commit de6f3c6,
transcribed (checked against that commit's ``monte_carlo``: equal to the bit). With the same
noise draws (run ``i`` seeded ``seed + i``), :func:`~og_planner.core.evaluation.monte_carlo.
monte_carlo` must give every run's true states, estimates, covariances and NEES to ``1e-10``
relative (:data:`RTOL`: round-off fed back over the steps); with replanning, up to and including
the step of a run's first replan (the belief the replanner is given), and ``1e-6`` after it (the
optimizer converges to its tolerance from that belief, so the batched arithmetic's round-off
moves the new plan by ~1e-9). Also the same verdicts (success, updates, NIS windows, gated
steps), 3-sigma checks, replan events, and the same counts of steps without a measurement or
with an unusable one: for the EKF, the iterated EKF and the SLR filter, on
``paper_range_squared`` (the evaluated initial path) and ``paper_range`` (the T-LQG plan), with
and without the Mahalanobis gate, with replanning (``deviation``, ``every`` 2 steps), on a
unicycle with bearings, and through a landmark (a bearing sensor gives no measurement, the range
EKF cannot linearize). ``simulate_run`` is the reference's run as well. Issue 17: the diff-drive
scenarios (``diff_drive_range``; ``diff_drive_range_bearing`` with its uncertain beacons, drawn
once per run; and a variant whose third beacon lies behind the robot, so that its bearings cross
the ``+-pi`` cut), every filter, with and without replanning.
"""
from __future__ import annotations

import numpy as np
import pytest

from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo, simulate_run
from og_planner.core.execution.replan_policy import ReplanPolicy
from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.plan_result import evaluate
from per_run_reference import reference_run

#: Relative tolerance per run and step; the absolute one is ``ATOL_SCALE`` times the largest
#: magnitude of the compared array (entries near 0). Each step's arithmetic is the same to
#: ~1e-16, but the closed loop feeds every estimate back through the range model's ill-conditioned
#: updates: after 7 steps the difference grew to 2.6e-12 with OpenBLAS's Prescott kernel
#: (OPENBLAS_CORETYPE=Prescott; < 1e-12 with this machine's default one), hence 1e-10.
RTOL, REPLAN_RTOL, ATOL_SCALE = 1e-10, 1e-6, 1e-2
SEED = 3
FILTERS = ('ekf', 'iekf', 'slr')
#: The reference replans as the loop did before issue 22: every successful replan followed, a
#: goal out of reach refused (``accept='always'``, ``relax_goal=False``).
_BEFORE_22 = {'accept': 'always', 'relax_goal': False}
POLICIES = {'deviation': {'mode': 'deviation', **_BEFORE_22},
            'every 2': {'mode': 'every', 'period': 2, **_BEFORE_22}}
VERDICT_FIELDS = ('success', 'updates', 'windows', 'inconsistent_windows', 'gated_steps')


def _unicycle_bearing() -> PlanningProblem:
    """Return a unicycle with bearings; the path crosses the ``+-pi`` cut of landmark 4."""
    return PlanningProblem(
        start_mean=np.array([0.0, 0.0, 0.3]), initial_covariance=np.diag([0.02, 0.03, 0.01]),
        goal=np.array([2.0, 1.5]), goal_radius=0.25, horizon=6, control_bound=1.0,
        control_weight=np.zeros((2, 2)), process_noise=np.diag([0.01, 0.01, 0.002]),
        measurement_noise=0.003, motion_model='unicycle', observation_model='bearing',
        landmarks=np.array([[3.0, 0.75], [1.0, -1.0], [-0.5, 2.0], [2.5, 3.0]]),
        landmark_ids=np.array([4, 0, 9, 2]), distance_coeff=0.01).validate()


def _through_landmark(kind: str):
    """Return a noise-free path that stops on landmark 0 at step 3 (P: the prior's)."""
    problem = load_scenario('paper_range_squared').copy(observation_model=kind).validate()
    K, start = problem.horizon, problem.start_mean
    U = np.tile((problem.landmarks[0] - start) / 3.0, (K, 1))
    U[3:] = 0.0
    X = start + np.cumsum(np.vstack([np.zeros(2), U]), axis=0)
    return problem, (X, U, np.repeat(problem.initial_covariance[None], K + 1, axis=0))


@pytest.fixture(scope='module')
def plans():
    """``{(name, objective): (problem, (states, controls, planned_P))}``."""
    out = {}
    for name, objective in (('paper_range_squared', 'initial'), ('paper_range_squared', 'tlqg'),
                            ('paper_range', 'tlqg'), ('unicycle_bearing', 'initial')):
        problem = (_unicycle_bearing() if name == 'unicycle_bearing'
                   else load_scenario(name).validate())
        res = (evaluate(problem, problem.initial_guess()) if objective == 'initial' else
               plan(problem, PlanSettings(objective=objective), problem.initial_guess()))
        assert res.status in ('evaluated', 'converged')
        out[name, objective] = problem, (res.states, res.controls, res.planned_P)
    return out


#: The plan each scenario executes without replanning (the T-LQG plan when replanning).
PLAN_OF = {'paper_range_squared': 'initial', 'paper_range': 'tlqg', 'unicycle_bearing': 'initial'}


def _close(actual, expected, rtol: float, what: str) -> None:
    expected = np.asarray(expected, dtype=float)
    finite = np.isfinite(expected)
    scale = float(np.abs(expected[finite]).max()) if finite.any() else 1.0
    np.testing.assert_allclose(np.asarray(actual, dtype=float), expected, rtol=rtol,
                               atol=ATOL_SCALE * rtol * scale, equal_nan=True, err_msg=what)


def _settings(filter='ekf', gate=None, replan=None):
    """Return the execution settings and the reference's keywords of one execution."""
    ex = ExecutionSettings(filter=filter, gate_probability=gate,
                           objective='tlqg' if replan else None,
                           replan=ReplanPolicy(**replan) if replan else None)
    return ex, {'filter': filter, 'gate_probability': gate, 'replan': replan,
                'objective': 'tlqg' if replan else None}


def _check_verdict(verdict, ref: dict, what: str) -> None:
    for name in VERDICT_FIELDS:
        assert getattr(verdict, name) == ref['verdict'][name], (what, name)


def _close_split(actual, expected, first_replan, rtol_after: float, what: str) -> None:
    """Rows ``0..first_replan`` to :data:`RTOL`, the rows after a replan to ``rtol_after``."""
    cut = len(expected) if first_replan is None else first_replan + 1
    _close(np.asarray(actual)[:cut], np.asarray(expected)[:cut], RTOL, what)
    if cut < len(expected):
        _close(np.asarray(actual)[cut:], np.asarray(expected)[cut:], rtol_after,
               f'{what} after the replan at step {first_replan}')


def _first_replan(ref: dict):
    return next((step for step, ok in ref['events'] if ok), None)


def _assert_equals_reference(problem, plan_arrays, ex, ref_kw, runs, rtol,
                             simulate_noise=True):
    """Run the Monte Carlo and the reference runs; compare run by run; return the references."""
    X, U, P = plan_arrays
    mc = monte_carlo(problem, X, U, P, MonteCarloSettings(
        runs=runs, seed=SEED, simulate_noise=simulate_noise, bootstrap=10, execution=ex))
    refs = [reference_run(problem, X, U, P, seed=SEED + i, simulate_noise=simulate_noise,
                          **ref_kw) for i in range(runs)]
    aborted = [i for i, r in enumerate(refs) if r['aborted'] is not None]
    diverged = [i for i, r in enumerate(refs) if r['aborted'] is None and not (
        np.all(np.isfinite(r['estimates'])) and np.all(np.isfinite(r['covariances'])))]
    assert list(mc.aborted_runs) == aborted and list(mc.diverged_runs) == diverged
    used = [i for i in range(runs) if i not in aborted + diverged]
    assert mc.used_runs == len(used)
    for k, i in enumerate(used):  # the per-run arrays hold the used runs only
        for name in ('true_states', 'estimates', 'covariances', 'nees'):
            _close_split(getattr(mc, name)[k], refs[i][name], _first_replan(refs[i]), rtol,
                         f'run {i} {name}')
    for i, ref in enumerate(refs):
        _check_verdict(mc.verdicts[i], ref, f'run {i}')
        assert bool(mc.within_sigma[i]) == bool(ref['within_sigma']), f'run {i}'
        assert [(int(e.step), bool(e.ok)) for e in mc.replan_events[i]] == ref['events'], i
    assert mc.singular_steps == sum(len(r['singular_steps']) for r in refs)
    assert mc.not_updated_steps == sum(len(r['not_updated_steps']) for r in refs)
    return refs


@pytest.mark.parametrize('gate', [None, 0.99])
@pytest.mark.parametrize('filter', FILTERS)
@pytest.mark.parametrize('name', ['paper_range_squared', 'paper_range'])
def test_every_filter_equals_the_reference(plans, name, filter, gate):
    problem, plan_arrays = plans[name, PLAN_OF[name]]
    ex, kw = _settings(filter, gate)
    refs = _assert_equals_reference(problem, plan_arrays, ex, kw, runs=20, rtol=RTOL)
    gated = sum(r['verdict']['gated_steps'] for r in refs)
    assert (gated > 0) == (gate is not None)  # the gate did reject measurements
    assert any(r['verdict']['success'] for r in refs)


@pytest.mark.parametrize('policy', sorted(POLICIES))
@pytest.mark.parametrize('filter', FILTERS)
@pytest.mark.parametrize('name', ['paper_range_squared', 'paper_range'])
def test_replanning_equals_the_reference(plans, name, filter, policy):
    problem, plan_arrays = plans[name, 'tlqg']
    ex, kw = _settings(filter, 0.99, POLICIES[policy])
    refs = _assert_equals_reference(problem, plan_arrays, ex, kw, runs=10, rtol=REPLAN_RTOL)
    assert sum(ok for r in refs for _, ok in r['events']) >= 10  # replans happened


@pytest.mark.parametrize('filter', FILTERS)
def test_monitor_and_weights_equal_the_reference(plans, filter):
    """Sliding NIS windows (2 updates, two-sided 50 % band), other LQR weights, confidence."""
    problem, plan_arrays = plans['paper_range', 'tlqg']
    settings = {'consistency': {'window': 2, 'probability': 0.5, 'tails': 'both',
                                'max_inconsistent_fraction': 0.5},
                'lqr_state_weight': [2.0, 1.0], 'lqr_control_weight': [0.5],
                'goal_confidence': 0.5}
    refs = _assert_equals_reference(problem, plan_arrays,
                                    ExecutionSettings(filter=filter, **settings),
                                    {'filter': filter, **settings}, runs=20, rtol=RTOL)
    assert sum(r['verdict']['inconsistent_windows'] for r in refs) > 0
    assert all(r['verdict']['windows'] > 1 for r in refs)
    assert 0 < sum(r['verdict']['success'] for r in refs) < len(refs)


@pytest.mark.parametrize('filter', FILTERS)
def test_unicycle_with_bearings_equals_the_reference(plans, filter):
    problem, plan_arrays = plans['unicycle_bearing', 'initial']
    ex, kw = _settings(filter, 0.99)
    _assert_equals_reference(problem, plan_arrays, ex, kw, runs=20, rtol=RTOL)


#: Issue 17's scenarios (and the range + bearing one with a beacon behind the robot).
DIFF_DRIVE = ('diff_drive_range', 'diff_drive_range_bearing', 'range_bearing_behind')
#: Replanning policies of the diff-drive runs (replans of the evaluated straight line).
DIFF_DRIVE_POLICIES = {'none': None, 'every 25': {'mode': 'every', 'period': 25, **_BEFORE_22},
                       'deviation': {'mode': 'deviation', **_BEFORE_22}}


@pytest.fixture(scope='module')
def diff_drive_plans():
    """``{name: (problem, (states, controls, planned_P))}``: the evaluated initial paths."""
    out = {}
    for name in DIFF_DRIVE:
        if name == 'range_bearing_behind':
            base = load_scenario('diff_drive_range_bearing')
            problem = base.copy(landmarks=[[1.0, -0.8], [2.6, 0.4], [-1.0, 0.02]]).validate()
        else:
            problem = load_scenario(name).validate()
        res = evaluate(problem, problem.initial_guess())
        assert res.status == 'evaluated'
        out[name] = problem, (res.states, res.controls, res.planned_P)
    return out


@pytest.mark.parametrize('policy', sorted(DIFF_DRIVE_POLICIES))
@pytest.mark.parametrize('filter', FILTERS)
@pytest.mark.parametrize('name', DIFF_DRIVE)
def test_diff_drive_equals_the_reference(diff_drive_plans, name, filter, policy):
    """The unicycle with range (+ bearing) beacons: run by run to 1e-10, replans included."""
    problem, plan_arrays = diff_drive_plans[name]
    replan = DIFF_DRIVE_POLICIES[policy]
    objective = 'initial' if replan else None
    ex = ExecutionSettings(filter=filter, gate_probability=0.99, objective=objective,
                           replan=ReplanPolicy(**replan) if replan else None)
    kw = {'filter': filter, 'gate_probability': 0.99, 'replan': replan, 'objective': objective}
    # Few runs: each is 100 steps of the per-run reference (~0.2 s); the runs' alignment
    # (run i seeded seed + i, beacons drawn per run) shows from the second run on.
    refs = _assert_equals_reference(problem, plan_arrays, ex, kw, runs=3 if replan else 4,
                                    rtol=RTOL)
    assert any(r['verdict']['updates'] > 0 for r in refs)
    if policy == 'every 25':
        assert all(sum(ok for _, ok in r['events']) == 3 for r in refs)


@pytest.mark.parametrize('filter', ['ekf', 'iekf'])
@pytest.mark.parametrize('kind', ['bearing', 'range', 'range_squared'])
def test_steps_on_a_landmark_equal_the_reference(kind, filter):
    """Bearing: no measurement (singular); range: x^- on the landmark, not updated."""
    problem, plan_arrays = _through_landmark(kind)
    ex, kw = _settings(filter)
    refs = _assert_equals_reference(problem, plan_arrays, ex, kw, runs=2, rtol=RTOL,
                                    simulate_noise=False)
    K = problem.horizon
    assert [r['singular_steps'] for r in refs] == [list(range(3, K + 1)) if kind == 'bearing'
                                                  else []] * 2
    assert [r['not_updated_steps'] for r in refs] == [list(range(3, K + 1)) if kind == 'range'
                                                     else []] * 2


@pytest.mark.parametrize('name, filter, gate, policy, seed', [
    ('paper_range_squared', 'ekf', None, None, 0),
    ('paper_range', 'slr', 0.99, 'deviation', 11),
    ('unicycle_bearing', 'iekf', 0.99, None, 5),
])
def test_simulate_run_equals_the_reference(plans, name, filter, gate, policy, seed):
    problem, (X, U, P) = plans[name, 'tlqg' if policy else PLAN_OF[name]]
    ex, kw = _settings(filter, gate, POLICIES.get(policy))
    run = simulate_run(problem, X, U, P, ex, seed=seed)
    ref = reference_run(problem, X, U, P, seed=seed, **kw)
    rtol = REPLAN_RTOL if policy else RTOL
    for name in ('true_states', 'estimates', 'covariances', 'controls', 'nees'):
        first = _first_replan(ref)  # control t of step t: from the new plan at t = first
        _close_split(getattr(run, name), ref[name],
                     first - 1 if name == 'controls' and first is not None else first, rtol, name)
    assert list(run.singular_steps) == ref['singular_steps']
    assert list(run.not_updated_steps) == ref['not_updated_steps']
    assert [(int(e.step), bool(e.ok)) for e in run.events] == ref['events']
    assert bool(run.within_sigma) == bool(ref['within_sigma'])
    _check_verdict(run.verdict, ref, 'simulate_run')
    if policy:
        assert ref['events']
