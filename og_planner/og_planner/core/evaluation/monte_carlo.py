"""Monte-Carlo evaluation of a plan: N closed-loop executions of the tracker, offline, batched.

Each run is exactly one execution of ``tracker_node`` against ``sim_robot_node``, with the
same pieces and in the same order (``docs/ARCHITECTURE.md``, lockstep protocol), and all N
runs go through that loop at once, as arrays with a leading run axis
(:func:`~og_planner.core.execution.run.execute_runs`; chunks of :attr:`MonteCarloSettings.chunk`
runs bound the memory):

* the true systems are a :class:`~og_planner.core.execution.simulation.RobotBatch`: run ``i``
  draws from its own stream, ``numpy.random.default_rng(seed + i)``, exactly what the sim
  node's :class:`~og_planner.core.execution.simulation.RobotSimulator` draws after
  ``reset_robot`` with that seed (``x_0 ~ N(start_mean, Sigma_x0)``, then per step ``w_t``
  and ``nu``; with ``landmark_covariances`` its true beacons, drawn once from a stream of
  their own, :func:`~og_planner.core.execution.simulation.beacon_offsets`), whatever N and
  the chunk size;
* the filters are a :class:`~og_planner.core.estimation.ekf.BeliefBatch` started at the
  plan's prior ``(x^p_0, P^+_0)``, without the Mahalanobis gate unless
  :class:`~og_planner.core.execution.run.ExecutionSettings` ``gate_probability`` is given
  (the tracker gates by default: pass its ``gate_probability`` to match it), with the
  measurement update of the ``filter`` option: the EKF (default), the iterated EKF or the
  SLR filter (:func:`~og_planner.core.estimation.filters.check_filter`;
  :attr:`MonteCarloResult.filter` says which);
* the controller is the LQG feedback along the plan with the tracker's default LQR weights
  (:data:`~og_planner.core.planning.feedback.DEFAULT_LQR_STATE_WEIGHT`,
  :data:`~og_planner.core.planning.feedback.DEFAULT_LQR_CONTROL_WEIGHT`)::

      for t = 0..K-1:  U_t = loop.control(t)              clip(u^p_t - L_t (x_hat_t - x^p_t))
                       X_{t+1}, Z_{t+1} = robots.step(U_t)
                       loop.update(U_t, Z_{t+1})          predict and update, every run

  with ``loop`` a :class:`~og_planner.core.execution.replanning.ReplanningBatch` around a
  :class:`~og_planner.core.execution.closed_loop.ClosedLoopBatch`; their batches of one
  (``ReplanningLoop``, ``ClosedLoop``, ``BeliefEKF``) are what ``tracker_node`` steps around
  its ROS exchange with the robot. With a replanning policy (``ExecutionSettings.replan``,
  :class:`~og_planner.core.execution.replan_policy.ReplanPolicy`; default none) each run
  replans from its belief after an update when the policy says so (``docs/REPLANNING.md``)
  and follows its own plan from then on; the replans of a step are solved together, in
  :attr:`MonteCarloSettings.workers` processes. The
  :class:`~og_planner.core.estimation.consistency.ConsistencyMonitor` of the N runs gives each
  run's verdict (:attr:`MonteCarloResult.verdicts`), and the truth its 3-sigma check.

So run 0 with ``seed = s`` reproduces, number for number, the ROS execution after
``reset_robot(seed=s)``. (Runs ``i`` use seeds ``seed + i``: two Monte Carlos whose seeds
differ by less than ``runs`` share runs; space the seeds by ``runs`` for independent ones.)
One difference is deliberate: a bearing sensor on a landmark (its bearing is undefined, the
robot publishes no measurement) makes the ROS tracker time out; here that step is
predict-only, and such steps are counted (:attr:`MonteCarloResult.singular_steps`). A
range or range-squared sensor measures there; a filter whose predicted state sits on a range
landmark cannot linearize and does a predict-only step
(:attr:`RunTrace.not_updated_steps`).

Statistics per step ``t = 0..K`` over the runs, with ``e_t = x_t - x_hat_t``:

* the empirical mean squared error matrix ``E[e e^T]`` (:attr:`~MonteCarloResult.mse`) and
  its trace, the empirical error covariance (sample covariance of ``e``, ``ddof = 1``) and
  the mean error;
* the planned ``tr P^+_t``, the mean EKF covariance ``mean_i P_t`` and its trace;
* the mean NEES ``mean_i e^T P_t^{-1} e`` with the two-sided chi-square acceptance band of
  the mean over N runs (:func:`~og_planner.core.estimation.consistency.mean_nees_band`, 99 % by
  default);
* the executed/planned ratio ``tr MSE_t / tr P^+_t``;
* a bootstrap percentile band of ``tr MSE_t`` (resampling runs) and percentiles of the
  per-run squared error ``||e_t||^2``;

and the sums over ``t = 1..K`` of each (``t = 0`` is the shared prior).

No rclpy import here (numpy, scipy, tqdm for the progress bar).
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from og_planner.core.estimation.consistency import (
    ExecutionVerdict,
    bootstrap_mean_band,
    mean_nees_band,
)
from og_planner.core.estimation.filters import FilterSpec
from og_planner.core.models.errors import ProblemError
from og_planner.core.execution.run import (
    ExecutionSettings,
    RunBatch,
    RunTrace,
    check_plan,
    execute_runs,
    finite_or_none,
    reason_kind,
)
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.execution.replanning import ReplanEvent
from og_planner.core.execution.replan_policy import ReplanPolicy

__all__ = [
    'MonteCarloResult',
    'MonteCarloSettings',
    'monte_carlo',
    'simulate_run',
    'DEFAULT_RUNS',
    'DEFAULT_BAND_PROBABILITY',
    'DEFAULT_BOOTSTRAP',
    'BOOTSTRAP_LEVEL',
    'SQUARED_ERROR_PERCENTILES',
]

#: Default number of Monte-Carlo runs.
DEFAULT_RUNS = 2000
#: Probability of the two-sided mean-NEES acceptance band.
DEFAULT_BAND_PROBABILITY = 0.99
#: Bootstrap resamples of the runs for the band of ``tr MSE_t``.
DEFAULT_BOOTSTRAP = 1000
#: Coverage of the bootstrap percentile band of ``tr MSE_t``.
BOOTSTRAP_LEVEL = 0.95
#: Percentiles of the per-run squared error ``||e_t||^2`` that are kept.
SQUARED_ERROR_PERCENTILES = (10.0, 50.0, 90.0)


def simulate_run(problem: PlanningProblem, states: Any, controls: Any, planned_P: Any,
                 execution: Optional[ExecutionSettings] = None, *, seed: int = 0,
                 simulate_noise: bool = True) -> RunTrace:
    """One closed-loop execution of a plan, as ``tracker_node`` runs it after a seeded reset.

    Parameters
    ----------
    problem : PlanningProblem
        The true system and the models (as shared by every node).
    states : array_like, shape (K + 1, n_x)
        Planned means ``x^p_t``.
    controls : array_like, shape (K, n_u)
        Planned controls ``u^p_t``.
    planned_P : array_like, shape (K + 1, n_x, n_x)
        Planned covariances ``P^+_t``; ``planned_P[0]`` is the EKF's prior.
    execution : ExecutionSettings, optional
        The tracker's settings (filter, LQR weights, gate, replanning, consistency, goal
        confidence; :class:`~og_planner.core.execution.run.ExecutionSettings`, default its
        defaults: the EKF without gate, the tracker's LQR weights, no replanning).
    seed : int, optional
        Seed of the robot's reset (``reset_robot(seed=seed)``).
    simulate_noise : bool, optional
        The sim node's ``simulate_noise``: ``False`` gives ``x_0 = start_mean`` and no noise.

    Returns
    -------
    RunTrace

    Raises
    ------
    ProblemError
        Inconsistent plan, weights or seed.
    """
    ex = _execution(execution)
    X, U, P = check_plan(problem, states, controls, planned_P)
    return execute_runs(problem, ex, X, U, P, [seed], simulate_noise).trace(0)


def _execution(execution: Optional[ExecutionSettings]) -> ExecutionSettings:
    if execution is None:
        return ExecutionSettings()
    if not isinstance(execution, ExecutionSettings):
        raise ProblemError.for_field('execution', execution, 'must be an ExecutionSettings')
    return execution


@dataclass(frozen=True)
class MonteCarloSettings:
    """How a Monte Carlo runs (checked on construction, naming the field).

    Attributes
    ----------
    runs : int
        ``N >= 1`` (default 200; ``N >= 2`` for the error covariance).
    seed : int
        Run ``i`` resets the robot with ``seed + i`` (``>= 0``).
    simulate_noise : bool
        The sim node's ``simulate_noise`` (default True).
    band_probability : float
        Probability of the mean-NEES band (default 0.99).
    bootstrap : int
        Bootstrap resamples for the band of ``tr MSE_t`` (default 1000, ``>= 1``).
    execution : ExecutionSettings
        How every run executes (the same for every run; see :func:`simulate_run`).
    workers : int or None
        Processes that solve the replans of a step (replanning only; default None: every
        core of the machine, ``os.cpu_count()``; 1: in this process).
    chunk : int or None
        Runs stepped together (default None: as many as keep a chunk's arrays near 128 MB,
        at most 10,000). The results do not depend on it.
    """

    runs: int = DEFAULT_RUNS
    seed: int = 0
    simulate_noise: bool = True
    band_probability: float = DEFAULT_BAND_PROBABILITY
    bootstrap: int = DEFAULT_BOOTSTRAP
    execution: ExecutionSettings = field(default_factory=ExecutionSettings)
    workers: Optional[int] = None
    chunk: Optional[int] = None

    def __post_init__(self) -> None:
        """Check the counts, the seed and the execution settings."""
        for name, low in (('runs', 1), ('seed', 0), ('bootstrap', 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise ProblemError.for_field(name, v, f'must be an integer >= {low}')
        for name in ('workers', 'chunk'):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer))
                                  or v < 1):
                raise ProblemError.for_field(name, v, 'must be None or an integer >= 1')
        _execution(self.execution)

    def chunk_runs(self, horizon: int, n_x: int) -> int:
        """Return the runs per chunk for a plan of ``horizon`` steps and ``n_x`` states."""
        if self.chunk is not None:
            return int(self.chunk)
        per_run = (horizon + 1) * (n_x * n_x + 4 * n_x + 4) * 8  # bytes of a run's arrays
        return int(max(1, min(10_000, (128 << 20) // per_run)))


@dataclass
class MonteCarloResult:
    """Statistics of N closed-loop executions of one plan (see the module docstring).

    Per-step arrays have ``K + 1`` entries, ``t = 0..K``; ``sum_*`` values add ``t = 1..K``.

    Attributes
    ----------
    runs : int
        Runs executed (``N``).
    seed : int
        Run ``i`` was reset with ``seed + i``.
    horizon, n_x : int
    lqr_state_weight, lqr_control_weight : list of float
        The LQR weights used.
    simulate_noise : bool
    used_runs : int
        Runs in the statistics: those whose EKF stayed finite.
    diverged_runs : list of int
        Indices of runs left out (non-finite estimate or covariance).
    true_states, estimates : ndarray, shape (N, K + 1, n_x)
    covariances : ndarray, shape (N, K + 1, n_x, n_x)
    nees : ndarray, shape (N, K + 1)
    planned_P : ndarray, shape (K + 1, n_x, n_x)
    planned_trace : ndarray, shape (K + 1,)
    mse : ndarray, shape (K + 1, n_x, n_x)
        ``mean_i e e^T``.
    mse_trace : ndarray, shape (K + 1,)
    error_covariance : ndarray, shape (K + 1, n_x, n_x)
        Sample covariance of ``e`` (``ddof = 1``).
    error_covariance_trace : ndarray, shape (K + 1,)
    mean_error : ndarray, shape (K + 1, n_x)
    mean_P : ndarray, shape (K + 1, n_x, n_x)
        Mean EKF covariance.
    mean_P_trace : ndarray, shape (K + 1,)
    mean_nees : ndarray, shape (K + 1,)
    nees_band : (float, float)
        Acceptance band of the mean NEES at :attr:`band_probability`.
    band_probability : float
    ratio : ndarray, shape (K + 1,)
        ``mse_trace / planned_trace``.
    mse_trace_band : ndarray, shape (2, K + 1)
        Bootstrap percentile band (level :attr:`bootstrap_level`) of ``mse_trace``.
    sum_mse_trace_band : (float, float)
        The same band for ``sum_mse_trace``.
    bootstrap, bootstrap_level : int, float
    squared_error_percentiles : dict
        ``{percentile: ndarray (K + 1,)}`` of the per-run ``||e_t||^2``.
    singular_steps : int
        (run, step) pairs without a measurement (a bearing sensor on a landmark).
    not_updated_steps : int
        (run, step) pairs predict-only because the filter did not apply the measurement
        (gated or unusable).
    elapsed : float
        Wall time [s].
    filter : FilterSpec
        The filter model of the executions (EKF, iterated EKF or SLR).
    gate_probability : float or None
        The executions' Mahalanobis gate (None: none).
    replan : ReplanPolicy
        The replanning policy of the executions (mode ``none``: no replanning).
    objective : str or None
        The plan's objective (what a replan optimizes).
    verdicts : list of ExecutionVerdict
        Per run (all ``N``, diverged and aborted ones included).
    within_sigma : ndarray of bool, shape (N,)
        Per run: the final error within 3 sigma of the final ``P``.
    replan_events : list of list of ReplanEvent
        Per run, its replan attempts.
    aborted_runs : list of int
        Runs stopped by a failed replan (``on_failure="abort"``); not in the statistics.
    ambiguous_steps : int
        (run, step) pairs after which the belief was ambiguous (a second mode carried weight,
        the Gaussian-sum filter; per run in each verdict's ``ambiguous_steps``).
    """

    runs: int
    seed: int
    horizon: int
    n_x: int
    lqr_state_weight: List[float]
    lqr_control_weight: List[float]
    simulate_noise: bool
    used_runs: int
    diverged_runs: List[int]
    true_states: np.ndarray
    estimates: np.ndarray
    covariances: np.ndarray
    nees: np.ndarray
    planned_P: np.ndarray
    planned_trace: np.ndarray
    mse: np.ndarray
    mse_trace: np.ndarray
    error_covariance: np.ndarray
    error_covariance_trace: np.ndarray
    mean_error: np.ndarray
    mean_P: np.ndarray
    mean_P_trace: np.ndarray
    mean_nees: np.ndarray
    nees_band: Tuple[float, float]
    band_probability: float
    ratio: np.ndarray
    mse_trace_band: np.ndarray
    sum_mse_trace_band: Tuple[float, float]
    bootstrap: int
    bootstrap_level: float
    squared_error_percentiles: Dict[float, np.ndarray]
    singular_steps: int
    not_updated_steps: int
    elapsed: float
    filter: FilterSpec = field(default_factory=FilterSpec)
    gate_probability: Optional[float] = None
    replan: ReplanPolicy = field(default_factory=ReplanPolicy)
    objective: Optional[str] = None
    verdicts: List[ExecutionVerdict] = field(default_factory=list)
    within_sigma: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    replan_events: List[List[ReplanEvent]] = field(default_factory=list)
    aborted_runs: List[int] = field(default_factory=list)
    ambiguous_steps: int = 0

    # -- verdicts and replans ------------------------------------------------------------
    @property
    def success_fraction(self) -> float:
        """Fraction of all runs whose verdict is success."""
        return (sum(1 for v in self.verdicts if v.success) / len(self.verdicts)
                if self.verdicts else float('nan'))

    @property
    def within_sigma_fraction(self) -> float:
        """Fraction of all runs ending with the error within 3 sigma of the final ``P``."""
        w = np.asarray(self.within_sigma, dtype=bool)
        return float(w.mean()) if w.size else float('nan')

    @property
    def replans_per_run(self) -> float:
        """Mean number of successful replans per run."""
        return (float(np.mean([sum(e.ok for e in ev) for ev in self.replan_events]))
                if self.replan_events else 0.0)

    @property
    def failed_replans(self) -> int:
        """Failed replans over all runs."""
        return sum(1 for ev in self.replan_events for e in ev if not e.ok)

    @property
    def replan_latencies(self) -> np.ndarray:
        """Seconds per successful replan, over all runs."""
        return np.array([e.latency for ev in self.replan_events for e in ev if e.ok])

    @property
    def failure_reasons(self) -> Dict[str, int]:
        """How many runs failed for each kind of reason (the reason's first words)."""
        out: Dict[str, int] = {}
        for v in self.verdicts:
            for r in v.reasons:
                key = reason_kind(r)
                out[key] = out.get(key, 0) + 1
        return out

    # -- sums over t = 1..K ------------------------------------------------------------
    @property
    def sum_planned_trace(self) -> float:
        """``sum_{t=1}^K tr P^+_t``."""
        return float(self.planned_trace[1:].sum())

    @property
    def sum_mse_trace(self) -> float:
        """``sum_{t=1}^K tr MSE_t`` (the executed estimation error)."""
        return float(self.mse_trace[1:].sum())

    @property
    def sum_error_covariance_trace(self) -> float:
        """``sum_{t=1}^K tr Cov(e_t)``."""
        return float(self.error_covariance_trace[1:].sum())

    @property
    def sum_mean_P_trace(self) -> float:
        """``sum_{t=1}^K tr mean_i P_t`` (what the executed EKFs believed)."""
        return float(self.mean_P_trace[1:].sum())

    @property
    def sum_mean_nees(self) -> float:
        """``sum_{t=1}^K`` mean NEES (``K n_x`` for a consistent filter)."""
        return float(self.mean_nees[1:].sum())

    @property
    def sum_ratio(self) -> float:
        """``sum_mse_trace / sum_planned_trace`` (executed/planned over the horizon)."""
        planned = self.sum_planned_trace
        return self.sum_mse_trace / planned if planned > 0 else float('nan')

    @property
    def nees_inside(self) -> np.ndarray:
        """Per step: is the mean NEES inside :attr:`nees_band`? shape (K + 1,)."""
        lo, hi = self.nees_band
        return (self.mean_nees >= lo) & (self.mean_nees <= hi)

    @property
    def nees_outside_steps(self) -> List[int]:
        """Steps ``t = 1..K`` whose mean NEES is outside the band."""
        return [t for t in range(1, self.horizon + 1) if not self.nees_inside[t]]

    # -- plain data ----------------------------------------------------------------------
    def summary(self) -> Dict[str, Any]:
        """JSON-able statistics (no per-run arrays): everything the report draws."""
        def lst(a: np.ndarray) -> list:
            return np.asarray(a, dtype=float).tolist()

        return {
            'runs': int(self.runs), 'seed': int(self.seed), 'horizon': int(self.horizon),
            'n_x': int(self.n_x), 'used_runs': int(self.used_runs),
            'diverged_runs': [int(i) for i in self.diverged_runs],
            'lqr_state_weight': [float(v) for v in self.lqr_state_weight],
            'lqr_control_weight': [float(v) for v in self.lqr_control_weight],
            'simulate_noise': bool(self.simulate_noise),
            'planned_trace': lst(self.planned_trace),
            'mse_trace': lst(self.mse_trace),
            'mse': lst(self.mse),
            'error_covariance_trace': lst(self.error_covariance_trace),
            'mean_error': lst(self.mean_error),
            'mean_P_trace': lst(self.mean_P_trace),
            'mean_P': lst(self.mean_P),
            'mean_nees': lst(self.mean_nees),
            'nees_band': [float(v) for v in self.nees_band],
            'band_probability': float(self.band_probability),
            'nees_inside': [bool(v) for v in self.nees_inside],
            'nees_outside_steps': self.nees_outside_steps,
            'ratio': lst(self.ratio),
            'mse_trace_band': lst(self.mse_trace_band),
            'bootstrap': int(self.bootstrap), 'bootstrap_level': float(self.bootstrap_level),
            'squared_error_percentiles': {f'{k:g}': lst(v)
                                          for k, v in self.squared_error_percentiles.items()},
            'singular_steps': int(self.singular_steps),
            'not_updated_steps': int(self.not_updated_steps),
            'ambiguous_steps': int(self.ambiguous_steps),
            'elapsed': float(self.elapsed),
            'filter': self.filter.to_dict(),
            'replan': self.replan.to_dict(),
            'objective': self.objective,
            'success_fraction': finite_or_none(self.success_fraction),
            'within_sigma_fraction': finite_or_none(self.within_sigma_fraction),
            'replans_per_run': float(self.replans_per_run),
            'failed_replans': int(self.failed_replans),
            'replan_latency_median': (float(np.median(self.replan_latencies))
                                      if self.replan_latencies.size else None),
            'aborted_runs': [int(i) for i in self.aborted_runs],
            'failure_reasons': self.failure_reasons,
            'sum_planned_trace': self.sum_planned_trace,
            'sum_mse_trace': self.sum_mse_trace,
            'sum_mse_trace_band': [float(v) for v in self.sum_mse_trace_band],
            'sum_error_covariance_trace': self.sum_error_covariance_trace,
            'sum_mean_P_trace': self.sum_mean_P_trace,
            'sum_mean_nees': self.sum_mean_nees,
            'sum_ratio': self.sum_ratio,
        }


def _statistics(batch: RunBatch, planned_P: np.ndarray, band_probability: float,
                bootstrap: int, seed: int) -> Dict[str, Any]:
    used = batch.finite & np.array([a is None for a in batch.aborted], dtype=bool)
    N = int(used.sum())
    n = planned_P.shape[1]
    if N == 0:
        raise ProblemError.for_field('runs', used.size,
                                     'every run diverged (non-finite EKF) or aborted')
    X, Xh, P = batch.true_states[used], batch.estimates[used], batch.covariances[used]
    E = X - Xh
    mse = np.einsum('rti,rtj->tij', E, E) / N
    mean_error = E.mean(axis=0)
    D = E - mean_error
    err_cov = (np.einsum('rti,rtj->tij', D, D) / (N - 1) if N > 1
               else np.full_like(mse, np.nan))
    sq = np.einsum('rti,rti->rt', E, E)
    planned_trace = np.trace(planned_P, axis1=1, axis2=2)
    mse_trace = np.trace(mse, axis1=1, axis2=2)
    # Bootstrap over runs (a generator of its own, so the runs' streams are untouched).
    band, sum_band = bootstrap_mean_band(sq, int(bootstrap), BOOTSTRAP_LEVEL, int(seed))
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = np.where(planned_trace > 0, mse_trace / planned_trace, np.nan)
    nees = batch.nees[used]
    return {
        'used_runs': N,
        'true_states': X, 'estimates': Xh, 'covariances': P,
        'nees': nees,
        'planned_P': planned_P, 'planned_trace': planned_trace,
        'mse': mse, 'mse_trace': mse_trace,
        'error_covariance': err_cov,
        'error_covariance_trace': np.trace(err_cov, axis1=1, axis2=2),
        'mean_error': mean_error,
        'mean_P': P.mean(axis=0), 'mean_P_trace': np.trace(P.mean(axis=0), axis1=1, axis2=2),
        'mean_nees': nees.mean(axis=0),
        'nees_band': mean_nees_band(N, n, band_probability),
        'ratio': ratio,
        'mse_trace_band': band, 'sum_mse_trace_band': sum_band,
        'squared_error_percentiles': {
            p: np.percentile(sq, p, axis=0) for p in SQUARED_ERROR_PERCENTILES},
    }


def _concatenate(parts: List[RunBatch]) -> RunBatch:
    if len(parts) == 1:
        return parts[0]
    cat = {name: np.concatenate([getattr(b, name) for b in parts])
           for name in ('seeds', 'true_states', 'estimates', 'covariances', 'controls', 'nees',
                        'singular', 'not_updated', 'revision', 'within_sigma', 'ambiguous')}
    return RunBatch(events=[e for b in parts for e in b.events],
                    verdicts=[v for b in parts for v in b.verdicts],
                    aborted=[a for b in parts for a in b.aborted], **cat)


def monte_carlo(problem: PlanningProblem, states: Any, controls: Any, planned_P: Any,
                settings: Optional[MonteCarloSettings] = None, *, progress: bool = False,
                label: str = 'monte carlo') -> MonteCarloResult:
    """N closed-loop executions of a plan with the tracker's EKF and LQG feedback.

    Parameters
    ----------
    problem : PlanningProblem
        The true system and the models.
    states : array_like, shape (K + 1, n_x)
        Planned means ``x^p_t``.
    controls : array_like, shape (K, n_u)
        Planned controls ``u^p_t``.
    planned_P : array_like, shape (K + 1, n_x, n_x)
        Planned covariances ``P^+_t`` (``planned_P[0]``: the EKF prior).
    settings : MonteCarloSettings, optional
        Runs, seed, noise, band, bootstrap and the execution settings (default
        ``MonteCarloSettings()``: 200 runs from seed 0 with the tracker's defaults).
    progress : bool, optional
        Show a tqdm progress bar on stderr.
    label : str, optional
        Description of the progress bar.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    ProblemError
        Bad plan or settings, or every run diverged.

    Examples
    --------
    >>> from og_planner.core.planning.plan_result import evaluate
    >>> from og_planner.core.models.scenarios import load_scenario
    >>> p = load_scenario('paper_range_squared').validate()
    >>> ev = evaluate(p, p.initial_guess())
    >>> mc = monte_carlo(p, ev.states, ev.controls, ev.evolution.P_post,
    ...                  MonteCarloSettings(runs=20))
    >>> mc.mse_trace.shape
    (8,)
    """
    t0 = time.perf_counter()
    s = MonteCarloSettings() if settings is None else settings
    if not isinstance(s, MonteCarloSettings):
        raise ProblemError.for_field('settings', s, 'must be a MonteCarloSettings')
    ex = s.execution
    runs, seed = int(s.runs), int(s.seed)
    X, U, P = check_plan(problem, states, controls, planned_P)
    chunk = s.chunk_runs(U.shape[0], X.shape[1])
    workers = int(s.workers if s.workers is not None else (os.cpu_count() or 1))

    from tqdm import tqdm  # only for the progress bar

    parts: List[RunBatch] = []
    with tqdm(total=runs, desc=label, unit='run', file=sys.stderr,
              disable=not progress, leave=False) as bar:
        for start in range(0, runs, chunk):
            seeds = np.arange(seed + start, seed + min(runs, start + chunk))
            parts.append(execute_runs(problem, ex, X, U, P, seeds, s.simulate_noise, workers))
            bar.update(seeds.size)
    batch = _concatenate(parts)
    stats = _statistics(batch, P, s.band_probability, s.bootstrap, seed)
    used_finite = batch.finite
    aborted = np.array([a is not None for a in batch.aborted], dtype=bool)
    return MonteCarloResult(
        runs=runs, seed=seed, horizon=int(U.shape[0]), n_x=int(X.shape[1]),
        lqr_state_weight=[float(v) for v in np.ravel(ex.lqr_state_weight)],
        lqr_control_weight=[float(v) for v in np.ravel(ex.lqr_control_weight)],
        simulate_noise=bool(s.simulate_noise),
        diverged_runs=[int(i) for i in np.flatnonzero(~used_finite & ~aborted)],
        aborted_runs=[int(i) for i in np.flatnonzero(aborted)],
        replan=ex.replan, objective=ex.objective,
        verdicts=batch.verdicts,
        within_sigma=batch.within_sigma.astype(bool),
        replan_events=[list(ev) for ev in batch.events],
        band_probability=float(s.band_probability), bootstrap=int(s.bootstrap),
        bootstrap_level=BOOTSTRAP_LEVEL,
        singular_steps=int(batch.singular.sum()),
        not_updated_steps=int(batch.not_updated.sum()),
        ambiguous_steps=int(batch.ambiguous.sum()),
        elapsed=time.perf_counter() - t0,
        filter=ex.filter, gate_probability=ex.gate_probability,
        **stats,
    )
