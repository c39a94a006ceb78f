"""Run reports: planned vs executed covariance, Monte Carlo, the paper's claims, figures.

From a plain-data :class:`RunRecord` (per plan: label, objective, measure, solver status,
iterations, solve time, the planned states / controls / ``P^+``, the executed EKF beliefs
and the ground truth when there are any, and a Monte-Carlo result; the scenario, its
problem and the seeds) :func:`write_report` writes into one folder:

``summary.json``
    Every number of the report and everything needed to redraw each figure (the figures
    are drawn *from* this data, after a JSON round trip).
``report.md``
    The table initial / OG / T-LQG — planned ``Σ tr P⁺``, executed EKF ``Σ tr P``, Monte
    Carlo ``Σ tr MSE`` (with its bootstrap band), executed/planned ratio, NEES summary,
    solve time, status — per-step tables, and the verdicts on the paper's claims.
``trajectories.png``
    Paper Figs. 1 / 3: landmarks as light discs, start (green diamond), goal region
    (purple circle), the initial path (dashed orange) and each optimized path (solid: OG
    red, T-LQG cyan) with the 1-σ ellipses of the position block of ``P⁺_t``; one panel
    per optimized plan, as in the paper (executed EKF means dotted when recorded).
``trace_planned.png``
    Paper Figs. 2 / 4: ``tr P⁺_t`` over ``t`` for the three plans.
``planned_vs_executed.png``
    Per plan: planned ``tr P⁺_t``, the Monte-Carlo ``tr MSE_t = mean_i ||x_t − x̂_t||²``
    with its 95 % bootstrap percentile band (1000 resamples of the runs), the 10–90 %
    percentile range of the per-run ``||x_t − x̂_t||²``, the mean EKF ``tr P_t``, and the
    executed EKF ``tr P_t`` of the (ROS or replayed) execution.
``nees.png``
    Mean NEES per step with the two-sided 99 % band of the mean over N runs.

All sums are over ``t = 1..K`` (``t = 0`` is the shared prior). The claims of the paper's
Section V (:data:`CLAIMS`) are judged on the planned ``Σ tr P⁺`` — what the paper's
Figs. 2 and 4 show — and, as a second check, on the Monte-Carlo ``Σ tr MSE`` of the
executions; "close" means a relative spread ``(max − min) / min`` of at most
:data:`CLOSE_THRESHOLD` (10 %).

Entry points
------------
``og-report <bag> [-o OUT]`` (:func:`main`)
    Rebuilds the report from a recorded bag alone: the plans from ``planned_trajectory``,
    the executions from ``executed_belief`` (or the ``execute`` action feedback), the truth
    from ``ground_truth_state``, the run settings (scenario, seeds, Monte-Carlo runs, LQR
    weights, solver statistics) from the ``run_info`` record (:func:`make_run_info`), and
    re-runs the Monte Carlo from the recorded plans with the recorded seeds. An unfinished
    bag (recorder killed) is first repaired in place (:mod:`og_planner.bag_recovery`; the
    original kept as ``<bag>.unfinished``) and the report says so and how many messages
    were recovered. A missing, empty, foreign or unrecoverable bag (or one without plans)
    ends with exit code 1 and one line on stderr saying which.
``og-report-all [-o ROOT]`` (:func:`main_all`, :func:`report_all`)
    Offline with the core only (no ROS graph): plans initial / OG / T-LQG of every paper
    scenario with :mod:`og_planner.core.optimizer`, replays one execution per plan
    (the seed of ``og-demo``), runs the Monte Carlo, and writes
    ``ROOT/<timestamp>/<scenario>/`` reports plus ``ROOT/<timestamp>/report.md`` with the
    claim verdicts.

No rclpy import here; matplotlib draws with the Agg canvas (no display needed). Reading a
bag needs the sourced workspace (message definitions, :mod:`og_planner.conversions`).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.errors import ProblemError
from og_planner.core.lqg import DEFAULT_LQR_CONTROL_WEIGHT, DEFAULT_LQR_STATE_WEIGHT
from og_planner.core.monte_carlo import (DEFAULT_RUNS, MonteCarloResult, monte_carlo,
                                         simulate_run)
from og_planner.core.problem import PlanningProblem

__all__ = [
    'CLAIMS', 'CLOSE_THRESHOLD', 'COLORS', 'ClaimVerdict', 'PLAN_ORDER', 'PlanRecord',
    'RUN_INFO_TOPIC', 'RUN_INFO_TYPE', 'ReportError', 'RunRecord', 'evaluate_claims',
    'main', 'main_all', 'make_run_info', 'offline_record', 'parse_run_info',
    'plot_nees', 'plot_planned_traces', 'plot_planned_vs_executed', 'plot_trajectories',
    'record_from_bag', 'render_markdown', 'report_all', 'summarize', 'write_report',
]

#: Summary format identifier and version (``summary.json``).
SUMMARY_FORMAT = 'og_planner/report-summary'
SUMMARY_VERSION = 1

#: The plans of a run, in the order of the tables: (label, objective, measure).
PLAN_ORDER: Tuple[Tuple[str, str, str], ...] = (
    ('initial', 'initial', ''), ('og', 'og', 'condition_number'), ('tlqg', 'tlqg', ''))

#: Display names of the plan labels.
TITLES = {'initial': 'initial path', 'og': 'OG (condition number)', 'tlqg': 'T-LQG',
          'sfim': 'SFIM'}

#: Line colours: the paper's dashed orange initial path; OG and T-LQG distinct (cyan is
#: the paper's colour of the optimized path, kept for T-LQG).
COLORS = {'initial': '#ff7f0e', 'og': '#d62728', 'tlqg': '#17becf', 'sfim': '#9467bd'}
_FALLBACK_COLORS = ('#1f77b4', '#2ca02c', '#8c564b', '#e377c2', '#7f7f7f')

#: Relative spread ``(max - min) / min`` of ``Σ tr P⁺`` up to which plans count as close.
CLOSE_THRESHOLD = 0.10

#: Radius [m] of the light disc drawn around each landmark (a drawing choice only).
LANDMARK_DISC_RADIUS = 0.15

#: The paper's Section V claims per scenario (ids, see :data:`CLAIM_STATEMENTS`).
CLAIMS: Mapping[str, Tuple[str, ...]] = {
    'paper_range_squared': ('og_worse_than_initial', 'tlqg_best'),
    'paper_range': ('og_worse_than_initial', 'tlqg_best'),
    'paper_range_low_noise': ('all_close',),
}

#: What each claim says, with ``{metric}`` for the quantity compared.
CLAIM_STATEMENTS = {
    'og_worse_than_initial': 'the OG-based (condition-number) trajectory has a larger '
                             '{metric} than the initial path',
    'tlqg_best': 'the T-LQG trajectory has the smallest {metric} of the three',
    'all_close': 'the three trajectories are close: (max − min) / min of {metric} '
                 f'≤ {CLOSE_THRESHOLD:.0%}',
}

#: The paper's words for each claim (Section V), quoted in the report.
CLAIM_SOURCES = {
    'og_worse_than_initial': 'Sec. V-A: "the OG-based trajectory actually under-performs the '
                             'initial trajectory as well" (V-B: "resembles the results of '
                             'Fig. 2a")',
    'tlqg_best': 'Sec. V-A: "the trajectory designed based on the covariance evolution '
                 'performs better than the other ones"',
    'all_close': 'Sec. V-C: "the trace of covariance evolution ... indicates only a slight '
                 'difference between the three trajectories"',
}

#: Metrics the claims are judged on: key in the table rows -> display name.
CLAIM_METRICS = {'sum_planned_trace': 'Σ tr P⁺ (planned)',
                 'mc_sum_mse_trace': 'Σ tr MSE (Monte Carlo)'}

#: The run-info record ``og-demo`` publishes for ``og-report``: topic and type.
RUN_INFO_TOPIC = 'run_info'
RUN_INFO_TYPE = 'std_msgs/msg/String'
RUN_INFO_FORMAT = 'og_planner/run_info'

FIGURES = {'trajectories': 'trajectories.png', 'trace_planned': 'trace_planned.png',
           'planned_vs_executed': 'planned_vs_executed.png', 'nees': 'nees.png'}


class ReportError(ValueError):
    """A report that cannot be made (bag without plans, bad run_info); one-line message."""


# ---------------------------------------------------------------------------------------
# The run record
# ---------------------------------------------------------------------------------------

@dataclass
class PlanRecord:
    """One plan of a run and what became of it (plain data).

    Attributes
    ----------
    label : str
        ``initial``, ``og``, ``tlqg`` (or another name).
    objective, measure : str
        The planner's objective and Gramian measure (``''`` when none).
    status : str
        Solver status (``converged``, ``evaluated``, ..., ``unknown``).
    iterations : int or None
    solve_time : float or None
        [s].
    states : ndarray, shape (K + 1, n_x)
        Planned means ``x^p_t``.
    controls : ndarray, shape (K, n_u)
    covariances : ndarray, shape (K + 1, n_x, n_x)
        Planned ``P^+_t``.
    objective_value : float
    message : str
        Solver message.
    executed_means, executed_covariances : ndarray or None
        The executed EKF beliefs ``x̂_t, P_t`` (``t = 0..k``, ``k <= K``).
    executed_source : str
        Where they come from (``ROS execution``, ``offline replay``, ...).
    executed_message : str
        The execution's outcome message.
    truth : ndarray or None
        True states ``x_t`` of that execution.
    execution_seed : int or None
        The robot's reset seed of that execution.
    monte_carlo : MonteCarloResult or None
    notes : list of str
        Anything worth saying about this plan (mismatches, missing data).
    """

    label: str
    objective: str
    measure: str
    status: str
    iterations: Optional[int]
    solve_time: Optional[float]
    states: np.ndarray
    controls: np.ndarray
    covariances: np.ndarray
    objective_value: float = float('nan')
    message: str = ''
    executed_means: Optional[np.ndarray] = None
    executed_covariances: Optional[np.ndarray] = None
    executed_source: str = ''
    executed_message: str = ''
    truth: Optional[np.ndarray] = None
    execution_seed: Optional[int] = None
    monte_carlo: Optional[MonteCarloResult] = None
    notes: List[str] = field(default_factory=list)

    @property
    def planned_trace(self) -> np.ndarray:
        """``tr P^+_t``, ``t = 0..K``."""
        return np.trace(np.asarray(self.covariances, dtype=float), axis1=1, axis2=2)

    @property
    def sum_planned_trace(self) -> float:
        """``Σ_{t=1}^K tr P^+_t``."""
        return float(self.planned_trace[1:].sum())


@dataclass
class RunRecord:
    """A run: scenario, problem, settings and its plans (plain data).

    Attributes
    ----------
    scenario : str
        Scenario name (the claims are looked up by it; ``''`` for a custom problem).
    problem : PlanningProblem
    plans : list of PlanRecord
    seeds : dict
        ``{'execution': int or None, 'monte_carlo': int}``.
    monte_carlo_runs : int
    lqr_state_weight, lqr_control_weight : list of float
    source : str
        ``offline (og-report-all)``, ``bag <path>``, ...
    notes : list of str
    timing : dict
        Wall times [s] (``planning``, ``monte_carlo``, ...).
    """

    scenario: str
    problem: PlanningProblem
    plans: List[PlanRecord]
    seeds: Dict[str, Optional[int]]
    monte_carlo_runs: int
    lqr_state_weight: List[float] = field(default_factory=lambda: list(DEFAULT_LQR_STATE_WEIGHT))
    lqr_control_weight: List[float] = field(
        default_factory=lambda: list(DEFAULT_LQR_CONTROL_WEIGHT))
    source: str = ''
    notes: List[str] = field(default_factory=list)
    timing: Dict[str, float] = field(default_factory=dict)


# ---------------------------------------------------------------------------------------
# Claims
# ---------------------------------------------------------------------------------------

@dataclass
class ClaimVerdict:
    """The verdict on one claim of the paper for one metric.

    Attributes
    ----------
    scenario, claim : str
        Scenario and claim id (:data:`CLAIMS`).
    metric : str
        Key of the compared quantity (:data:`CLAIM_METRICS`).
    statement : str
        The claim in words, for that metric.
    confirmed : bool or None
        ``None`` when it cannot be judged (a plan or number missing).
    values : dict
        ``{label: value}`` compared.
    detail : str
        The comparison with its numbers.
    """

    scenario: str
    claim: str
    metric: str
    statement: str
    confirmed: Optional[bool]
    values: Dict[str, Optional[float]]
    detail: str

    @property
    def verdict(self) -> str:
        """``confirmed``, ``not confirmed`` or ``not evaluable``."""
        return {True: 'confirmed', False: 'not confirmed', None: 'not evaluable'}[self.confirmed]

    def to_dict(self) -> Dict[str, Any]:
        """Plain data."""
        return {'scenario': self.scenario, 'claim': self.claim, 'metric': self.metric,
                'statement': self.statement, 'confirmed': self.confirmed,
                'verdict': self.verdict, 'values': dict(self.values), 'detail': self.detail,
                'source': CLAIM_SOURCES.get(self.claim, '')}


def _fmt(v: Optional[float], digits: int = 4) -> str:
    if v is None or not isinstance(v, (int, float)) or not math.isfinite(v):
        return '—'
    return f'{v:.{digits}g}'


def evaluate_claims(scenario: str, values: Mapping[str, Optional[float]],
                    metric: str = 'sum_planned_trace',
                    threshold: float = CLOSE_THRESHOLD) -> List[ClaimVerdict]:
    """Judge the paper's claims for ``scenario`` on the given numbers.

    Parameters
    ----------
    scenario : str
        A key of :data:`CLAIMS`; other scenarios have no claims (empty list).
    values : mapping
        ``{'initial': v, 'og': v, 'tlqg': v}`` of the metric (missing or ``None`` / NaN:
        the claims needing it are not evaluable).
    metric : str, optional
        Key of :data:`CLAIM_METRICS` (default the planned ``Σ tr P⁺``).
    threshold : float, optional
        Relative spread for "close" (default :data:`CLOSE_THRESHOLD`).

    Returns
    -------
    list of ClaimVerdict
    """
    name = CLAIM_METRICS.get(metric, metric)
    out: List[ClaimVerdict] = []

    def get(label: str) -> Optional[float]:
        v = values.get(label)
        return float(v) if v is not None and math.isfinite(float(v)) else None

    for claim in CLAIMS.get(scenario, ()):
        statement = CLAIM_STATEMENTS[claim].format(metric=name)
        if claim == 'all_close':
            statement = statement.replace(f'{CLOSE_THRESHOLD:.0%}', f'{threshold:.0%}')
        vals = {k: get(k) for k in ('initial', 'og', 'tlqg')}
        missing = [k for k, v in vals.items() if v is None]
        if claim == 'og_worse_than_initial':
            vals = {k: vals[k] for k in ('initial', 'og')}
            missing = [k for k in missing if k in vals]
        if missing:
            out.append(ClaimVerdict(scenario, claim, metric, statement, None, vals,
                                    f'no value for {", ".join(missing)}'))
            continue
        if claim == 'og_worse_than_initial':
            og, ini = vals['og'], vals['initial']
            ok = og > ini
            detail = (f'OG {_fmt(og)} {">" if ok else "≤"} initial {_fmt(ini)} '
                      f'(OG/initial = {og / ini:.3f})' if ini > 0 else
                      f'OG {_fmt(og)}, initial {_fmt(ini)}')
        elif claim == 'tlqg_best':
            tl = vals['tlqg']
            others = {k: v for k, v in vals.items() if k != 'tlqg'}
            ok = all(tl < v for v in others.values())
            best = min(vals, key=lambda k: vals[k])
            detail = (f'T-LQG {_fmt(tl)}, OG {_fmt(vals["og"])}, initial '
                      f'{_fmt(vals["initial"])}: smallest is {TITLES.get(best, best)}')
        else:  # all_close
            lo, hi = min(vals.values()), max(vals.values())
            spread = (hi - lo) / lo if lo > 0 else float('inf')
            ok = spread <= threshold
            detail = (f'initial {_fmt(vals["initial"])}, OG {_fmt(vals["og"])}, T-LQG '
                      f'{_fmt(vals["tlqg"])}: spread (max − min)/min = {spread:.1%} '
                      f'{"≤" if ok else ">"} {threshold:.0%}')
        out.append(ClaimVerdict(scenario, claim, metric, statement, bool(ok), vals, detail))
    return out


# ---------------------------------------------------------------------------------------
# Summary (plain data; the figures are drawn from it)
# ---------------------------------------------------------------------------------------

def _clean(value: Any) -> Any:
    """JSON-safe data: arrays to lists, non-finite floats to ``None``."""
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, Mapping):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def _ellipses(states: np.ndarray, covariances: np.ndarray) -> List[List[float]]:
    """``[x, y, semi_major, semi_minor, yaw]`` of the 1-σ position ellipse per step."""
    from og_planner.core.geometry import covariance_ellipse  # noqa: PLC0415

    out = []
    for x, P in zip(np.asarray(states, dtype=float), np.asarray(covariances, dtype=float)):
        a, b, yaw = covariance_ellipse(P[:2, :2], 1.0)
        out.append([float(x[0]), float(x[1]), a, b, yaw])
    return out


def _plan_row(p: PlanRecord) -> Dict[str, Any]:
    """The report-table numbers of one plan."""
    mc = p.monte_carlo
    row: Dict[str, Any] = {
        'label': p.label, 'title': TITLES.get(p.label, p.label), 'status': p.status,
        'iterations': p.iterations, 'solve_time': p.solve_time,
        'sum_planned_trace': p.sum_planned_trace,
        'sum_executed_trace': None, 'executed_steps': None,
        'mc_sum_mse_trace': None, 'mc_sum_mse_trace_band': None,
        'mc_sum_mean_P_trace': None, 'ratio': None, 'mean_nees_min': None,
        'mean_nees_max': None, 'mean_nees_avg': None, 'nees_band': None,
        'nees_outside_steps': None, 'singular_steps': None, 'runs': None,
    }
    if p.executed_covariances is not None and len(p.executed_covariances) > 1:
        tr = np.trace(np.asarray(p.executed_covariances), axis1=1, axis2=2)
        row['sum_executed_trace'] = float(tr[1:].sum())
        row['executed_steps'] = int(len(tr) - 1)
    if mc is not None:
        nees1 = mc.mean_nees[1:]
        row.update({
            'mc_sum_mse_trace': mc.sum_mse_trace,
            'mc_sum_mse_trace_band': list(mc.sum_mse_trace_band),
            'mc_sum_mean_P_trace': mc.sum_mean_P_trace, 'ratio': mc.sum_ratio,
            'mean_nees_min': float(np.min(nees1)), 'mean_nees_max': float(np.max(nees1)),
            'mean_nees_avg': float(np.mean(nees1)), 'nees_band': list(mc.nees_band),
            'nees_outside_steps': mc.nees_outside_steps,
            'singular_steps': mc.singular_steps, 'runs': mc.used_runs,
        })
    return row


def _replay_check(record: RunRecord, p: PlanRecord) -> Optional[Dict[str, Any]]:
    """Compare the executed beliefs with the offline replay of the same seed."""
    if p.executed_means is None or p.execution_seed is None or p.executed_source.startswith(
            'offline'):
        return None
    try:
        run = simulate_run(record.problem, p.states, p.controls, p.covariances,
                           seed=int(p.execution_seed),
                           lqr_state_weight=record.lqr_state_weight,
                           lqr_control_weight=record.lqr_control_weight)
    except ProblemError as exc:
        return {'seed': int(p.execution_seed), 'error': str(exc)}
    k = min(len(p.executed_means), len(run.estimates))
    dm = float(np.max(np.abs(np.asarray(p.executed_means)[:k] - run.estimates[:k])))
    dP = float(np.max(np.abs(np.asarray(p.executed_covariances)[:k] - run.covariances[:k])))
    out = {'seed': int(p.execution_seed), 'steps': k - 1, 'max_abs_mean_diff': dm,
           'max_abs_cov_diff': dP}
    if p.truth is not None:
        kt = min(len(p.truth), len(run.true_states))
        out['max_abs_truth_diff'] = float(np.max(np.abs(
            np.asarray(p.truth)[:kt] - run.true_states[:kt])))
    return out


def summarize(record: RunRecord) -> Dict[str, Any]:
    """Everything numeric of a report, as JSON-able data (the content of ``summary.json``).

    Parameters
    ----------
    record : RunRecord

    Returns
    -------
    dict
        ``scenario``, ``problem``, settings, ``plans`` (per plan: planned states, controls,
        covariances, traces, 1-σ ellipses, the executed beliefs and traces, the truth, the
        replay check and the Monte-Carlo statistics), ``table`` (the report's rows) and
        ``claims`` (verdicts on the planned and the Monte-Carlo sums).
    """
    problem = record.problem
    plans = []
    rows = []
    for p in record.plans:
        states = np.asarray(p.states, dtype=float)
        covs = np.asarray(p.covariances, dtype=float)
        entry: Dict[str, Any] = {
            'label': p.label, 'title': TITLES.get(p.label, p.label),
            'objective': p.objective, 'measure': p.measure, 'status': p.status,
            'iterations': p.iterations, 'solve_time': p.solve_time,
            'objective_value': p.objective_value, 'message': p.message,
            'states': states, 'controls': np.asarray(p.controls, dtype=float),
            'planned_covariances': covs, 'planned_trace': p.planned_trace,
            'sum_planned_trace': p.sum_planned_trace,
            'ellipses': _ellipses(states, covs),
            'executed': None, 'truth': None, 'execution_seed': p.execution_seed,
            'replay_check': _replay_check(record, p),
            'monte_carlo': p.monte_carlo.summary() if p.monte_carlo is not None else None,
            'notes': list(p.notes),
        }
        if p.executed_means is not None:
            ec = np.asarray(p.executed_covariances, dtype=float)
            entry['executed'] = {
                'source': p.executed_source, 'message': p.executed_message,
                'means': np.asarray(p.executed_means, dtype=float), 'covariances': ec,
                'trace': np.trace(ec, axis1=1, axis2=2),
                'sum_trace': float(np.trace(ec[1:], axis1=1, axis2=2).sum()),
                'steps': int(len(ec) - 1)}
        if p.truth is not None:
            entry['truth'] = np.asarray(p.truth, dtype=float)
        plans.append(entry)
        rows.append(_plan_row(p))
    claims = []
    for metric in CLAIM_METRICS:
        values = {r['label']: r[metric] for r in rows}
        claims += [c.to_dict() for c in evaluate_claims(record.scenario, values, metric)]
    summary = {
        'format': SUMMARY_FORMAT, 'version': SUMMARY_VERSION,
        'created': _dt.datetime.now(_dt.timezone.utc).isoformat(timespec='seconds'),
        'source': record.source, 'scenario': record.scenario,
        'problem': problem.to_dict(),
        'seeds': dict(record.seeds), 'monte_carlo_runs': int(record.monte_carlo_runs),
        'lqr_state_weight': [float(v) for v in record.lqr_state_weight],
        'lqr_control_weight': [float(v) for v in record.lqr_control_weight],
        'close_threshold': CLOSE_THRESHOLD, 'landmark_disc_radius': LANDMARK_DISC_RADIUS,
        'timing': dict(record.timing), 'notes': list(record.notes),
        'plans': plans, 'table': rows, 'claims': claims, 'figures': dict(FIGURES),
    }
    return _clean(summary)


# ---------------------------------------------------------------------------------------
# Figures (from the summary only)
# ---------------------------------------------------------------------------------------

def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415
    from matplotlib.figure import Figure  # noqa: PLC0415

    fig = Figure(figsize=(width, height), dpi=110, layout='constrained')
    FigureCanvasAgg(fig)
    return fig


def _color(label: str, index: int) -> str:
    return COLORS.get(label, _FALLBACK_COLORS[index % len(_FALLBACK_COLORS)])


def _arr(v: Any) -> np.ndarray:
    return np.asarray([np.nan if x is None else x for x in v], dtype=float) \
        if isinstance(v, list) and v and not isinstance(v[0], list) else \
        np.asarray(v, dtype=float)


def _legend_below(ax) -> None:
    ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=7,
              frameon=False)


def _draw_scene(ax, summary: Mapping[str, Any]) -> None:
    from matplotlib.patches import Circle  # noqa: PLC0415

    problem = summary['problem']
    r = float(summary.get('landmark_disc_radius', LANDMARK_DISC_RADIUS))
    for i, (lx, ly) in enumerate(problem['landmarks']):
        ax.add_patch(Circle((lx, ly), r, facecolor='#f2c94c', alpha=0.35, edgecolor='none',
                            label='information source' if i == 0 else None, zorder=1))
        ax.plot([lx], [ly], marker='*', color='#b8860b', markersize=7, zorder=2,
                linestyle='none')
    gx, gy = problem['goal']
    ax.add_patch(Circle((gx, gy), float(problem['goal_radius']), facecolor='none',
                        edgecolor='purple', linewidth=2.0, label='goal region', zorder=3))
    sx, sy = problem['start_mean'][:2]
    ax.plot([sx], [sy], marker='D', color='green', markersize=9, linestyle='none',
            label='start x̂₀', zorder=6)


def _draw_path(ax, plan: Mapping[str, Any], color: str, dashed: bool) -> None:
    from matplotlib.patches import Ellipse  # noqa: PLC0415

    X = _arr(plan['states'])
    ax.plot(X[:, 0], X[:, 1], linestyle='--' if dashed else '-', color=color,
            linewidth=1.8 if dashed else 2.2, marker='o', markersize=3,
            label=f'{plan["title"]} (planned)', zorder=5, gid=f'path:{plan["label"]}')
    for k, (cx, cy, a, b, yaw) in enumerate(plan['ellipses']):
        ax.add_patch(Ellipse((cx, cy), 2.0 * a, 2.0 * b, angle=math.degrees(yaw),
                             facecolor=color, alpha=0.12, edgecolor=color, linewidth=0.8,
                             zorder=4, gid=f'ellipse:{plan["label"]}:{k}',
                             label='1-σ ellipse of P⁺' if k == 0 and not dashed else None))
    ex = plan.get('executed')
    if ex is not None:
        M = _arr(ex['means'])
        ax.plot(M[:, 0], M[:, 1], linestyle=':', color=color, linewidth=1.0, marker='x',
                markersize=3, alpha=0.6, label=f'{plan["title"]} (executed EKF x̂)', zorder=5,
                gid=f'executed:{plan["label"]}')


def plot_trajectories(summary: Mapping[str, Any]):
    """Paper Figs. 1 / 3: one panel per optimized plan, with the initial path in each.

    Parameters
    ----------
    summary : mapping
        :func:`summarize` output (or ``summary.json`` loaded).

    Returns
    -------
    matplotlib.figure.Figure
    """
    plans = summary['plans']
    initial = next((p for p in plans if p['label'] == 'initial'), None)
    optimized = [p for p in plans if p['label'] != 'initial'] or ([initial] if initial else [])
    fig = _figure(5.2 * max(1, len(optimized)), 5.4)
    axes = fig.subplots(1, max(1, len(optimized)), squeeze=False)[0]
    letters = 'abcdefgh'
    for i, (ax, plan) in enumerate(zip(axes, optimized)):
        _draw_scene(ax, summary)
        if initial is not None and plan is not initial:
            _draw_path(ax, initial, _color('initial', 0), dashed=True)
        _draw_path(ax, plan, _color(plan['label'], i + 1), dashed=plan['label'] == 'initial')
        ax.set_aspect('equal', adjustable='datalim')
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        ax.grid(True, alpha=0.3)
        ax.set_title(f'({letters[i]}) {summary.get("scenario") or "problem"}: {plan["title"]}'
                     f' [{plan["status"]}]', fontsize=10)
        _legend_below(ax)
    return fig


def plot_planned_traces(summary: Mapping[str, Any]):
    """Paper Figs. 2 / 4: planned ``tr P⁺_t`` over ``t`` for every plan.

    Returns
    -------
    matplotlib.figure.Figure
        One axes; the line of each plan has ``gid = 'planned:<label>'``.
    """
    fig = _figure(6.0, 4.2)
    ax = fig.subplots()
    for i, plan in enumerate(summary['plans']):
        tr = _arr(plan['planned_trace'])
        ax.plot(np.arange(len(tr)), tr, marker='o', color=_color(plan['label'], i),
                linestyle='--' if plan['label'] == 'initial' else '-',
                label=f'{plan["title"]}: Σ tr P⁺ = {_fmt(plan["sum_planned_trace"])}',
                gid=f'planned:{plan["label"]}')
    ax.set_xlabel('time step t')
    ax.set_ylabel('tr P⁺_t (planned)')
    ax.set_title(f'{summary.get("scenario") or "problem"}: planned covariance evolution',
                 fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def plot_planned_vs_executed(summary: Mapping[str, Any]):
    """Planned ``tr P⁺_t`` vs the executions, per plan (one panel each).

    Drawn per panel: planned ``tr P⁺_t`` (line), Monte-Carlo ``tr MSE_t`` (circles) with its
    bootstrap percentile band (dark shade) and the 10–90 % range of the per-run squared
    error (light shade), the mean EKF ``tr P_t`` (dash-dot) and the executed EKF
    ``tr P_t`` (crosses).

    Returns
    -------
    matplotlib.figure.Figure
        Artists carry ``gid``s ``planned:<label>``, ``mse:<label>``,
        ``mse_band:<label>``, ``sq_band:<label>``, ``mean_P:<label>``,
        ``executed:<label>``.
    """
    plans = summary['plans']
    fig = _figure(4.6 * max(1, len(plans)), 4.2)
    axes = fig.subplots(1, max(1, len(plans)), squeeze=False, sharey=False)[0]
    for i, (ax, plan) in enumerate(zip(axes, plans)):
        color = _color(plan['label'], i)
        tr = _arr(plan['planned_trace'])
        t = np.arange(len(tr))
        ax.plot(t, tr, color=color, linewidth=2.0, label='planned tr P⁺',
                gid=f'planned:{plan["label"]}')
        mc = plan.get('monte_carlo')
        if mc is not None:
            band = _arr(mc['mse_trace_band'])
            pct = mc['squared_error_percentiles']
            lo, hi = _arr(pct['10']), _arr(pct['90'])
            ax.fill_between(t, lo, hi, color='gray', alpha=0.15,
                            label='per-run ‖x−x̂‖², 10–90 %', gid=f'sq_band:{plan["label"]}')
            ax.fill_between(t, band[0], band[1], color='black', alpha=0.25,
                            label=f'tr MSE {mc["bootstrap_level"]:.0%} bootstrap band',
                            gid=f'mse_band:{plan["label"]}')
            ax.plot(t, _arr(mc['mse_trace']), color='black', marker='o', markersize=4,
                    linewidth=1.0, label=f'Monte Carlo tr MSE (N = {mc["used_runs"]})',
                    gid=f'mse:{plan["label"]}')
            ax.plot(t, _arr(mc['mean_P_trace']), color=color, linestyle='-.',
                    linewidth=1.2, label='mean EKF tr P', gid=f'mean_P:{plan["label"]}')
        ex = plan.get('executed')
        if ex is not None:
            et = _arr(ex['trace'])
            ax.plot(np.arange(len(et)), et, color='#333333', marker='x', linestyle='none',
                    markersize=7, label=f'executed EKF tr P ({ex["source"]})',
                    gid=f'executed:{plan["label"]}')
        _log_scale_if_wide(ax, tr, mc)
        ax.set_xlabel('time step t')
        ax.set_ylabel('trace [m²]')
        ax.set_title(f'{plan["title"]}: planned vs executed', fontsize=10)
        ax.grid(True, alpha=0.3)
        _legend_below(ax)
    return fig


#: Above this ratio of the largest Monte-Carlo value to the smallest planned trace the
#: planned-vs-executed panel uses a log scale (else the planned line is flattened).
LOG_SCALE_RATIO = 30.0


def _log_scale_if_wide(ax, planned: np.ndarray, mc: Optional[Mapping[str, Any]]) -> None:
    if mc is None:
        return
    low = np.nanmin(np.concatenate([planned, _arr(mc['mse_trace']), _arr(mc['mean_P_trace'])]))
    high = np.nanmax(np.concatenate([_arr(mc['mse_trace_band'])[1],
                                     _arr(mc['squared_error_percentiles']['90'])]))
    if low > 0 and high / low > LOG_SCALE_RATIO:
        ax.set_yscale('log')
        ax.set_ylim(0.3 * low, 2.0 * high)


def plot_nees(summary: Mapping[str, Any]):
    """Mean NEES per step of every plan with the 99 % acceptance band of the mean.

    Returns
    -------
    matplotlib.figure.Figure
        Lines have ``gid = 'nees:<label>'``; the band ``gid = 'nees_band'``.
    """
    fig = _figure(6.0, 4.2)
    ax = fig.subplots()
    band = None
    for i, plan in enumerate(summary['plans']):
        mc = plan.get('monte_carlo')
        if mc is None:
            continue
        nees = _arr(mc['mean_nees'])
        ax.plot(np.arange(len(nees)), nees, marker='o', color=_color(plan['label'], i),
                label=plan['title'], gid=f'nees:{plan["label"]}')
        band = (mc['nees_band'], mc['band_probability'], mc['used_runs'], len(nees))
    if band is not None:
        (lo, hi), prob, runs, n = band
        ax.fill_between([0, n - 1], [lo, lo], [hi, hi], color='green', alpha=0.15,
                        label=f'{prob:.0%} band of the mean (N = {runs})', gid='nees_band')
        ax.set_yscale('log')
    ax.set_xlabel('time step t')
    ax.set_ylabel('mean NEES (n_x for a consistent EKF)')
    ax.set_title(f'{summary.get("scenario") or "problem"}: EKF consistency (Monte Carlo)',
                 fontsize=10)
    ax.grid(True, alpha=0.3, which='both')
    ax.legend(fontsize=8)
    return fig


_PLOTS = {'trajectories': plot_trajectories, 'trace_planned': plot_planned_traces,
          'planned_vs_executed': plot_planned_vs_executed, 'nees': plot_nees}


# ---------------------------------------------------------------------------------------
# Markdown
# ---------------------------------------------------------------------------------------

def _claims_table(claims: Sequence[Mapping[str, Any]], with_scenario: bool = False) -> List[str]:
    head = ('| scenario |' if with_scenario else '|') + \
        ' claim (paper Sec. V) | judged on | verdict | numbers |'
    lines = [head, '|' + '---|' * (5 if with_scenario else 4)]
    for c in claims:
        verdict = {'confirmed': '**confirmed**', 'not confirmed': '**not confirmed**'}.get(
            c['verdict'], c['verdict'])
        metric = CLAIM_METRICS.get(c['metric'], c['metric'])
        lines.append(('| ' + c['scenario'] + ' ' if with_scenario else '') +
                     f'| {c["statement"]} | {metric} | {verdict} | {c["detail"]} |')
    return lines


def render_markdown(summary: Mapping[str, Any]) -> str:
    """The ``report.md`` text of a summary.

    Parameters
    ----------
    summary : mapping
        :func:`summarize` output.

    Returns
    -------
    str
    """
    p = summary['problem']
    K = int(p['horizon'])
    rows = summary['table']
    runs = summary['monte_carlo_runs']
    lines = [f'# Run report: {summary.get("scenario") or "custom problem"}', '',
             f'Source: {summary.get("source") or "—"}. Created {summary["created"]}.', '',
             f'Problem: {p["motion_model"]}, {p["observation_model"]} observations of '
             f'{len(p["landmarks"])} landmarks {p["landmarks"]}, K = {K}, '
             f'Σx0 = {p["initial_covariance"]}, Σω = {p["process_noise"]}, '
             f'σν = {p["measurement_noise"]} (variance per landmark).', '',
             f'Seeds: execution {summary["seeds"].get("execution")}, Monte Carlo '
             f'{summary["seeds"].get("monte_carlo")} (run i is reset with seed + i); '
             f'{runs} Monte-Carlo runs per plan; tracker LQR weights W_x = '
             f'{summary["lqr_state_weight"]}, W_u = {summary["lqr_control_weight"]}.', '']
    timing = summary.get('timing') or {}
    if timing:
        lines += ['Wall time: ' + ', '.join(f'{k} {v:.2f} s' for k, v in timing.items()) +
                  '.', '']
    lines += ['## Planned vs executed', '',
              'Sums over t = 1..K. *Executed EKF Σ tr P*: the one execution of the plan '
              '(source in the per-plan section). *MC Σ tr MSE*: Monte-Carlo mean of '
              'Σ_t ‖x_t − x̂_t‖² with its 95 % bootstrap band. *Ratio*: MC Σ tr MSE / '
              'planned Σ tr P⁺ (1 when the plan predicts the executed error). *NEES*: the '
              'per-step mean NEES over the runs, min–max over t = 1..K, against the '
              'two-sided 99 % band of the mean (consistent: inside, ≈ n_x).', '',
              '| plan | status | iterations | solve time [ms] | planned Σ tr P⁺ | executed EKF '
              'Σ tr P | MC Σ tr MSE [95 % band] | MC mean-EKF Σ tr P | ratio | mean NEES '
              '(99 % band) | steps outside band |',
              '|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        band = r['mc_sum_mse_trace_band']
        nees = ('—' if r['mean_nees_min'] is None else
                f'{_fmt(r["mean_nees_min"], 3)}–{_fmt(r["mean_nees_max"], 3)} '
                f'({_fmt(r["nees_band"][0], 3)}–{_fmt(r["nees_band"][1], 3)})')
        outside = ('—' if r['nees_outside_steps'] is None
                   else f'{len(r["nees_outside_steps"])}/{K}')
        st = '—' if r['solve_time'] is None else f'{1e3 * r["solve_time"]:.1f}'
        lines.append(
            f'| {r["title"]} | {r["status"]} | {r["iterations"] if r["iterations"] is not None else "—"}'
            f' | {st} | {_fmt(r["sum_planned_trace"])} | {_fmt(r["sum_executed_trace"])} | '
            f'{_fmt(r["mc_sum_mse_trace"])}'
            f'{" [" + _fmt(band[0]) + ", " + _fmt(band[1]) + "]" if band else ""} | '
            f'{_fmt(r["mc_sum_mean_P_trace"])} | {_fmt(r["ratio"], 3)} | {nees} | {outside} |')
    lines += ['', '## The paper\'s claims', '']
    claims = summary['claims']
    if claims:
        lines += [f'Close means a relative spread (max − min)/min ≤ '
                  f'{summary["close_threshold"]:.0%}. Primary verdict: on the planned '
                  'Σ tr P⁺ (what the paper\'s Figs. 2/4 show); second row: the same claim '
                  'on the executed Monte-Carlo Σ tr MSE.', '']
        lines += _claims_table(claims)
        lines += [''] + [f'- {c["claim"]}: {c["source"]}' for c in claims
                         if c['metric'] == 'sum_planned_trace']
    else:
        lines.append('No claims of the paper for this problem.')
    lines += ['', '## Consistency of the EKF', '']
    for r in rows:
        if r['mean_nees_min'] is None:
            continue
        out = r['nees_outside_steps']
        verdict = ('consistent (every step inside the band)' if not out else
                   f'NOT consistent at steps {out}')
        lines.append(f'- {r["title"]}: mean NEES {_fmt(r["mean_nees_min"], 3)}–'
                     f'{_fmt(r["mean_nees_max"], 3)} over t = 1..{K} (n_x = {len(p["start_mean"])};'
                     f' band {_fmt(r["nees_band"][0], 3)}–{_fmt(r["nees_band"][1], 3)}): '
                     f'{verdict}; executed/planned ratio {_fmt(r["ratio"], 3)}'
                     f'{"; " + str(r["singular_steps"]) + " predict-only steps (state on a landmark)" if r["singular_steps"] else ""}.')
    lines += ['', '## Per plan', '']
    for plan in summary['plans']:
        mc = plan.get('monte_carlo')
        ex = plan.get('executed')
        lines += [f'### {plan["title"]}', '',
                  f'objective `{plan["objective"]}`{" / " + plan["measure"] if plan["measure"] else ""},'
                  f' status {plan["status"]}, objective value {_fmt(plan["objective_value"])}'
                  f'{": " + plan["message"] if plan["message"] else ""}.']
        if ex is not None:
            lines.append(f'Execution: {ex["source"]} (reset seed {plan["execution_seed"]}), '
                         f'{ex["steps"]} steps{"; " + ex["message"] if ex["message"] else ""}.')
        rc = plan.get('replay_check')
        if rc:
            if 'error' in rc:
                lines.append(f'Offline replay of seed {rc["seed"]}: failed: {rc["error"]}.')
            else:
                lines.append(
                    f'Offline replay with seed {rc["seed"]} (the same true system, EKF and LQG '
                    f'offline): max |Δx̂| = {rc["max_abs_mean_diff"]:.3g}, max |ΔP| = '
                    f'{rc["max_abs_cov_diff"]:.3g}'
                    + (f', max |Δx_true| = {rc["max_abs_truth_diff"]:.3g}'
                       if 'max_abs_truth_diff' in rc else '') + '.')
        for note in plan.get('notes') or []:
            lines.append(f'Note: {note}')
        lines += ['', '| t | planned tr P⁺ | executed tr P | MC tr MSE | MC mean tr P | '
                  'ratio | mean NEES |', '|---|---|---|---|---|---|---|']
        for t in range(len(plan['planned_trace'])):
            et = ex['trace'][t] if ex is not None and t < len(ex['trace']) else None
            lines.append(
                f'| {t} | {_fmt(plan["planned_trace"][t])} | {_fmt(et)} | '
                f'{_fmt(mc["mse_trace"][t]) if mc else "—"} | '
                f'{_fmt(mc["mean_P_trace"][t]) if mc else "—"} | '
                f'{_fmt(mc["ratio"][t], 3) if mc else "—"} | '
                f'{_fmt(mc["mean_nees"][t], 3) if mc else "—"} |')
        lines.append('')
    notes = summary.get('notes') or []
    if notes:
        lines += ['## Notes', ''] + [f'- {n}' for n in notes] + ['']
    lines += ['## Figures', '',
              '- `trajectories.png`: landmarks (light discs), start (green diamond), goal '
              'region (purple circle), initial path (dashed orange), optimized paths (solid), '
              '1-σ ellipses of P⁺ along each.',
              '- `trace_planned.png`: planned tr P⁺_t of the three plans.',
              '- `planned_vs_executed.png`: planned tr P⁺_t, Monte-Carlo tr MSE_t with its '
              '95 % bootstrap percentile band (1000 resamples of the runs) and the 10–90 % '
              'percentile range of the per-run ‖x_t − x̂_t‖², mean EKF tr P_t, executed EKF '
              'tr P_t.',
              '- `nees.png`: mean NEES per step and the 99 % band of the mean.', '']
    for key, name in summary['figures'].items():
        lines.append(f'![{key}]({name})')
    return '\n'.join(lines) + '\n'


# ---------------------------------------------------------------------------------------
# Writing a report
# ---------------------------------------------------------------------------------------

def write_report(record: RunRecord, out_dir: os.PathLike) -> Dict[str, Path]:
    """Write ``summary.json``, ``report.md`` and the figures of a run into ``out_dir``.

    The figures are drawn from ``summary.json`` as written (after the JSON round trip), so
    they can be redrawn from it alone.

    Parameters
    ----------
    record : RunRecord
    out_dir : path-like
        Created if needed; existing files of the same names are replaced.

    Returns
    -------
    dict
        ``{'summary': path, 'report': path, <figure key>: path, ...}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(record)
    paths = {'summary': out / 'summary.json', 'report': out / 'report.md'}
    paths['summary'].write_text(json.dumps(summary, indent=1, allow_nan=False) + '\n',
                                encoding='utf-8')
    loaded = json.loads(paths['summary'].read_text(encoding='utf-8'))
    for key, name in loaded['figures'].items():
        fig = _PLOTS[key](loaded)
        fig.savefig(out / name)
        paths[key] = out / name
    paths['report'].write_text(render_markdown(loaded), encoding='utf-8')
    return paths


# ---------------------------------------------------------------------------------------
# Offline runs (core only)
# ---------------------------------------------------------------------------------------

def _run_monte_carlo(record: RunRecord, progress: bool) -> None:
    t0 = time.perf_counter()
    for p in record.plans:
        if not np.all(np.isfinite(p.covariances)):
            p.notes.append('no Monte Carlo: the plan has no finite covariances')
            continue
        p.monte_carlo = monte_carlo(
            record.problem, p.states, p.controls, p.covariances,
            runs=record.monte_carlo_runs, seed=int(record.seeds.get('monte_carlo') or 0),
            lqr_state_weight=record.lqr_state_weight,
            lqr_control_weight=record.lqr_control_weight, progress=progress,
            label=f'{record.scenario or "problem"} {p.label}')
    record.timing['monte_carlo'] = time.perf_counter() - t0


def offline_record(scenario: str, runs: int = DEFAULT_RUNS, seed: int = 0,
                   execution_seed: Optional[int] = 0, progress: bool = False,
                   max_iterations: int = 200) -> RunRecord:
    """Plan, execute (offline replay) and Monte-Carlo the three plans of a scenario.

    Parameters
    ----------
    scenario : str
        A bundled scenario name or a problem file (:func:`~og_planner.core.scenarios.load_scenario`).
    runs : int, optional
        Monte-Carlo runs per plan (default 200).
    seed : int, optional
        Monte-Carlo seed (run ``i``: ``seed + i``).
    execution_seed : int or None, optional
        Seed of the one replayed execution per plan — what ``og-demo --seed`` gives through
        the ROS graph (default 0); ``None``: no execution.
    progress : bool, optional
        tqdm progress bars on stderr.
    max_iterations : int, optional
        Solver iteration limit.

    Returns
    -------
    RunRecord
    """
    from og_planner.core.optimizer import evaluate, plan  # noqa: PLC0415
    from og_planner.core.scenarios import load_scenario  # noqa: PLC0415

    problem = load_scenario(scenario).validate()
    name = problem.name or str(scenario)
    record = RunRecord(scenario=name, problem=problem, plans=[],
                       seeds={'execution': execution_seed, 'monte_carlo': int(seed)},
                       monte_carlo_runs=int(runs), source='offline (og-report-all: core '
                       'optimizer, RobotSimulator + BeliefEKF + LQGTracker; no ROS graph)')
    t0 = time.perf_counter()
    for label, objective, measure in PLAN_ORDER:
        if objective == 'initial':
            res = evaluate(problem, problem.initial_guess())
        else:
            res = plan(problem, objective, measure or None, max_iterations=max_iterations)
        covs = (res.evolution.P_post if res.evolution is not None else
                np.full((problem.horizon + 1, len(problem.start_mean),
                         len(problem.start_mean)), np.nan))
        record.plans.append(PlanRecord(
            label=label, objective=objective, measure=res.measure or '', status=res.status,
            iterations=int(res.iterations), solve_time=float(res.solve_time),
            states=np.asarray(res.states), controls=np.asarray(res.controls),
            covariances=np.asarray(covs), objective_value=float(res.objective_value),
            message=str(res.message)))
    record.timing['planning'] = time.perf_counter() - t0
    if execution_seed is not None:
        for p in record.plans:
            if not np.all(np.isfinite(p.covariances)):
                continue
            run = simulate_run(problem, p.states, p.controls, p.covariances,
                               seed=int(execution_seed),
                               lqr_state_weight=record.lqr_state_weight,
                               lqr_control_weight=record.lqr_control_weight)
            p.executed_means, p.executed_covariances = run.estimates, run.covariances
            p.truth, p.execution_seed = run.true_states, int(execution_seed)
            p.executed_source = 'offline replay'
            p.executed_message = ('the ROS execution after reset_robot(seed='
                                  f'{execution_seed}) gives the same numbers')
    _run_monte_carlo(record, progress)
    return record


def timestamp_dir(root: Path) -> Path:
    """A new ``root/<YYYYmmdd-HHMMSS>`` path (suffixed when it exists already)."""
    stamp = _dt.datetime.now().strftime('%Y%m%d-%H%M%S')
    path = root / stamp
    k = 1
    while path.exists():
        path = root / f'{stamp}-{k}'
        k += 1
    return path


def offline_intro(runs: int, seed: int, execution_seed: Optional[int]) -> str:
    """How :func:`report_all` made its numbers (the top-level report's first paragraph)."""
    return (f'Offline with the planning core only (no ROS graph): for each scenario the '
            f'initial path (evaluated), the OG plan (condition number) and the T-LQG plan '
            f'(og_planner.core.optimizer), one replayed execution per plan (reset seed '
            f'{execution_seed}, what `og-demo --seed {execution_seed}` executes), and '
            f'{runs} Monte-Carlo closed-loop runs per plan (seed {seed}: run i is reset '
            f'with {seed} + i) with the tracker\'s EKF and LQG feedback.')


def _planning_time_text(summary: Dict[str, Any]) -> str:
    """How long the scenario's planning took: the offline report's wall time, or for a run
    through the ROS graph (planned by the planner node, no wall time of its own) the sum of
    the plans' solve times."""
    wall = (summary.get('timing') or {}).get('planning')
    if wall is not None:
        return f'planning {wall:.2f} s'
    solve = [p.get('solve_time') for p in summary.get('plans', [])]
    solve = [float(v) for v in solve if v is not None]
    if not solve:
        return 'planning time not recorded'
    return f'planner node solve time {sum(solve):.3f} s'


def _top_level_markdown(results: Sequence[Tuple[str, Dict[str, Any]]], runs: int,
                        intro: str) -> str:
    lines = ['# og_planner: the paper\'s Section V claims, re-run', '', intro, '',
             f'Claims are judged on the planned Σ_{{t=1..K}} tr P⁺_t (the quantity of the '
             f'paper\'s Figs. 2/4); the same claims on the Monte-Carlo Σ tr MSE of the '
             f'executions follow as a second check. "Close" means (max − min)/min ≤ '
             f'{CLOSE_THRESHOLD:.0%}.', '', '## Verdicts', '']
    primary = [c for _, s in results for c in s['claims'] if c['metric'] == 'sum_planned_trace']
    secondary = [c for _, s in results for c in s['claims']
                 if c['metric'] == 'mc_sum_mse_trace']
    lines += _claims_table(primary, with_scenario=True)
    lines += ['', '### The same claims on the executed error (Monte Carlo)', '']
    lines += _claims_table(secondary, with_scenario=True)
    lines += ['', '## Numbers', '',
              '| scenario | plan | status | planned Σ tr P⁺ | MC Σ tr MSE [95 % band] | ratio '
              '| mean NEES t=1..K | steps outside 99 % band | MC time [s] |',
              '|---|---|---|---|---|---|---|---|---|']
    for name, s in results:
        K = int(s['problem']['horizon'])
        for r in s['table']:
            band = r['mc_sum_mse_trace_band']
            mc_time = next((p['monte_carlo']['elapsed'] for p in s['plans']
                            if p['label'] == r['label'] and p['monte_carlo']), None)
            lines.append(
                f'| {name} | {r["title"]} | {r["status"]} | {_fmt(r["sum_planned_trace"])} | '
                f'{_fmt(r["mc_sum_mse_trace"])}'
                f'{" [" + _fmt(band[0]) + ", " + _fmt(band[1]) + "]" if band else ""} | '
                f'{_fmt(r["ratio"], 3)} | '
                f'{_fmt(r["mean_nees_min"], 3)}–{_fmt(r["mean_nees_max"], 3)} | '
                f'{"—" if r["nees_outside_steps"] is None else len(r["nees_outside_steps"])}/{K}'
                f' | {_fmt(mc_time, 3)} |')
    lines += ['', '## EKF consistency', '',
              'For a consistent EKF the mean NEES is ≈ n_x = 2 and inside the 99 % band of '
              'the mean over the runs at every step.', '']
    for name, s in results:
        for r in s['table']:
            if r['nees_outside_steps'] is None:
                continue
            K = int(s['problem']['horizon'])
            n_out = len(r['nees_outside_steps'])
            lines.append(f'- {name}, {r["title"]}: mean NEES {_fmt(r["mean_nees_min"], 3)}–'
                         f'{_fmt(r["mean_nees_max"], 3)} (band {_fmt(r["nees_band"][0], 3)}–'
                         f'{_fmt(r["nees_band"][1], 3)}), outside at {n_out}/{K} steps; '
                         f'executed/planned {_fmt(r["ratio"], 3)}.')
    lines += ['', '## Reports', '']
    for name, s in results:
        t = s.get('timing') or {}
        lines.append(f'- [{name}]({name}/report.md) ({_planning_time_text(s)},'
                     f' Monte Carlo {t.get("monte_carlo", float("nan")):.2f} s for '
                     f'{len(s["plans"])} plans × {runs} runs)')
    return '\n'.join(lines) + '\n'


def measure_sweep(problem: PlanningProblem) -> List[Dict[str, Any]]:
    """Plan ``problem`` with every Gramian measure, for the OG and the SFIM, and report the
    planned Σ tr P⁺ of each next to the initial path and T-LQG (the paper's figures show
    the condition number only; its companion report the others)."""
    from og_planner.core.gramian import MEASURES  # noqa: PLC0415
    from og_planner.core.optimizer import evaluate, plan  # noqa: PLC0415

    rows = [{'objective': 'initial', 'measure': '',
             'sum_trace': evaluate(problem, problem.initial_controls).sum_trace,
             'status': 'evaluated'}]
    tlqg = plan(problem, 'tlqg')
    rows.append({'objective': 'tlqg', 'measure': '', 'sum_trace': tlqg.sum_trace,
                 'status': tlqg.status})
    for objective in ('og', 'sfim'):
        for measure in MEASURES:
            r = plan(problem, objective, measure=measure)
            rows.append({'objective': objective, 'measure': measure,
                         'sum_trace': r.sum_trace, 'status': r.status})
    return rows


def _sweep_markdown(sweeps: Sequence[Tuple[str, List[Dict[str, Any]]]]) -> List[str]:
    if not sweeps:
        return []
    lines = ['', '## Every Gramian measure (planned Σ tr P⁺)', '',
             'The paper\'s figures use the condition number; here every measure of the OG and '
             'of the SFIM (Σν⁻¹-weighted), planned from the paper\'s initial path by the '
             'planning core. Worse than the initial path: ▲.', '']
    names = [f'{r["objective"]}/{r["measure"]}' if r['measure'] else r['objective']
             for r in sweeps[0][1]]
    lines.append('| plan | ' + ' | '.join(name for name, _ in sweeps) + ' |')
    lines.append('|---|' + '---|' * len(sweeps))
    for i, name in enumerate(names):
        cells = []
        for _, rows in sweeps:
            r, initial = rows[i], rows[0]['sum_trace']
            mark = ' ▲' if r['objective'] in ('og', 'sfim') and r['sum_trace'] > initial else ''
            status = '' if r['status'] in ('converged', 'evaluated') else f' ({r["status"]})'
            cells.append(f'{_fmt(r["sum_trace"])}{mark}{status}')
        lines.append(f'| {name} | ' + ' | '.join(cells) + ' |')
    return lines


def write_overview(root: Path, results: Sequence[Tuple[str, Dict[str, Any]]], runs: int,
                   seed: int, execution_seed: Optional[int], intro: str) -> Path:
    """Write ``root/report.md`` (claim verdicts of every scenario) and ``root/summary.json``.

    ``results`` holds ``(scenario, summary)`` pairs, each summary as written by
    :func:`write_report` into ``root/<scenario>/``; ``intro`` says how the runs were made.
    """
    from og_planner.core.scenarios import SCENARIOS, load_scenario  # noqa: PLC0415

    sweeps = [(name, measure_sweep(load_scenario(name))) for name, _ in results
              if name in SCENARIOS]
    (root / 'report.md').write_text(
        _top_level_markdown(results, runs, intro) + '\n'.join(_sweep_markdown(sweeps)) + '\n',
        encoding='utf-8')
    top = {'format': SUMMARY_FORMAT + '/all', 'version': SUMMARY_VERSION,
           'runs': runs, 'seed': seed, 'execution_seed': execution_seed,
           'close_threshold': CLOSE_THRESHOLD,
           'scenarios': {name: {'claims': s['claims'], 'table': s['table'],
                                'timing': s['timing']} for name, s in results},
           'measure_sweep': dict(sweeps)}
    (root / 'summary.json').write_text(json.dumps(_clean(top), indent=1, allow_nan=False) + '\n',
                                       encoding='utf-8')
    return root / 'report.md'


def report_all(out_root: os.PathLike = 'runs', runs: int = DEFAULT_RUNS, seed: int = 0,
               execution_seed: Optional[int] = 0, scenarios: Optional[Iterable[str]] = None,
               progress: bool = False) -> Path:
    """Offline reports of every paper scenario plus a top-level ``report.md``.

    Parameters
    ----------
    out_root : path-like, optional
        Parent folder; the run goes to ``out_root/<timestamp>/`` (default ``runs``).
    runs, seed, execution_seed, progress
        See :func:`offline_record`.
    scenarios : iterable of str, optional
        Default: :data:`og_planner.core.scenarios.SCENARIOS`.

    Returns
    -------
    Path
        The ``out_root/<timestamp>`` folder (``report.md``, ``summary.json``, one folder per
        scenario).
    """
    from og_planner.core.scenarios import SCENARIOS  # noqa: PLC0415

    names = list(scenarios) if scenarios is not None else list(SCENARIOS)
    root = timestamp_dir(Path(out_root))
    root.mkdir(parents=True)
    results = []
    for name in names:
        record = offline_record(name, runs=runs, seed=seed, execution_seed=execution_seed,
                                progress=progress)
        paths = write_report(record, root / record.scenario)
        results.append((record.scenario,
                        json.loads(paths['summary'].read_text(encoding='utf-8'))))
    write_overview(root, results, runs, seed, execution_seed,
                   offline_intro(runs, seed, execution_seed))
    return root


# ---------------------------------------------------------------------------------------
# Run info (written by og-demo into the bag) and bags
# ---------------------------------------------------------------------------------------

def make_run_info(scenario: str, plans: Sequence[Mapping[str, Any]],
                  execution_seed: Optional[int], monte_carlo_runs: int = DEFAULT_RUNS,
                  monte_carlo_seed: int = 0,
                  lqr_state_weight: Sequence[float] = DEFAULT_LQR_STATE_WEIGHT,
                  lqr_control_weight: Sequence[float] = DEFAULT_LQR_CONTROL_WEIGHT,
                  **extra: Any) -> str:
    """The JSON text ``og-demo`` publishes on :data:`RUN_INFO_TOPIC` (``std_msgs/String``).

    Parameters
    ----------
    scenario : str
        Scenario name (claims are looked up by it).
    plans : sequence of mapping
        One entry per plan, in the order of the ``planned_trajectory`` messages: ``label``,
        ``objective``, ``measure``, ``status`` (the Plan response's ``solver_status``),
        ``iterations``, ``solve_time`` [s], ``objective_value``, ``message``, ``executed``
        (bool: was it sent to ``execute``; executions are matched to plans in this order),
        ``execution_seed`` (the ``reset_robot`` seed before it), ``execution_message``.
    execution_seed : int or None
        Default reset seed of the executions.
    monte_carlo_runs, monte_carlo_seed : int
        What ``og-report`` re-runs.
    lqr_state_weight, lqr_control_weight : sequence of float
        The tracker's parameters during the run.
    **extra
        Anything else worth keeping (``params_file``, ``simulate_noise``, versions).

    Returns
    -------
    str
        ``{"format": "og_planner/run_info", "version": 1, "scenario": ..., "execution_seed":
        ..., "monte_carlo": {"runs": ..., "seed": ...}, "lqr_state_weight": [...],
        "lqr_control_weight": [...], "plans": [...], ...}``.
    """
    data = {'format': RUN_INFO_FORMAT, 'version': 1, 'scenario': scenario,
            'execution_seed': execution_seed,
            'monte_carlo': {'runs': int(monte_carlo_runs), 'seed': int(monte_carlo_seed)},
            'lqr_state_weight': [float(v) for v in lqr_state_weight],
            'lqr_control_weight': [float(v) for v in lqr_control_weight],
            'plans': [dict(p) for p in plans], **extra}
    return json.dumps(_clean(data))


def parse_run_info(text: str) -> Dict[str, Any]:
    """Parse and check a run-info JSON text (:func:`make_run_info`).

    Raises
    ------
    ReportError
        Not JSON, not an object, another format, or a field of the wrong type (named).
    """
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, TypeError) as exc:
        raise ReportError(f'run_info is not JSON ({exc})') from None
    if not isinstance(data, dict):
        raise ReportError('run_info: expected a JSON object')
    if data.get('format', RUN_INFO_FORMAT) != RUN_INFO_FORMAT:
        raise ReportError(f'run_info: format {data.get("format")!r}, expected '
                          f'{RUN_INFO_FORMAT!r}')
    mc = data.get('monte_carlo', {})
    checks = [('scenario', data.get('scenario', ''), str),
              ('monte_carlo', mc, dict),
              ('monte_carlo.runs', mc.get('runs', DEFAULT_RUNS) if isinstance(mc, dict) else 0, int),
              ('monte_carlo.seed', mc.get('seed', 0) if isinstance(mc, dict) else 0, int),
              ('plans', data.get('plans', []), list),
              ('lqr_state_weight', data.get('lqr_state_weight', [1.0]), list),
              ('lqr_control_weight', data.get('lqr_control_weight', [1.0]), list)]
    for name, value, kind in checks:
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise ReportError(f'run_info: {name} = {value!r} is not a {kind.__name__}')
    seed = data.get('execution_seed')
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool)):
        raise ReportError(f'run_info: execution_seed = {seed!r} is not an integer')
    return data


def _topic(topics: Iterable[str], name: str) -> Optional[str]:
    """The recorded topic for a relative name (``/name`` first, else ``/<ns>/name``)."""
    topics = sorted(topics)
    if '/' + name in topics:
        return '/' + name
    matches = [t for t in topics if t.endswith('/' + name)]
    return matches[0] if matches else None


def _episodes(beliefs: Sequence[Tuple[int, np.ndarray, np.ndarray]], start_step: int
              ) -> List[List[Tuple[int, np.ndarray, np.ndarray]]]:
    """Split a stream of (step, mean, cov) into executions at each ``step == start_step``."""
    out: List[List[Tuple[int, np.ndarray, np.ndarray]]] = []
    for item in beliefs:
        if item[0] == start_step or not out:
            out.append([])
        out[-1].append(item)
    return out


def _belief(msg: Any) -> Tuple[int, np.ndarray, np.ndarray]:
    from og_planner.conversions import belief_from_msg  # noqa: PLC0415

    mean, cov = belief_from_msg(msg)
    return int(msg.step), mean, cov


def _unique_samples(messages: Sequence[Any]) -> List[Any]:
    """The recorded messages without repeated deliveries of one sample (same header stamp).

    A transient-local subscription that loses and regains its match (e.g. a liveliness
    lapse on a loaded machine) receives the publisher's history again; a re-delivered
    sample carries the stamp and the content of the original (a new plan has a new stamp;
    bags written by tools that leave stamps at zero still differ in content).
    """
    seen = set()
    unique = []
    for bm in messages:
        stamp = bm.message.header.stamp
        key = (int(stamp.sec), int(stamp.nanosec), str(bm.message.header.frame_id),
               str(bm.message.objective), np.asarray(bm.message.controls, float).tobytes())
        if key in seen:
            continue
        seen.add(key)
        unique.append(bm)
    return unique


def record_from_bag(path: os.PathLike, runs: Optional[int] = None,
                    progress: bool = False) -> RunRecord:
    """Rebuild a run record from a recorded bag and re-run its Monte Carlo.

    Reads (topics relative, any namespace): ``planned_trajectory`` (the plans, in order),
    ``run_info`` (:func:`make_run_info`: scenario, seeds, Monte-Carlo runs, LQR weights,
    solver statistics), ``executed_belief`` (the executions, split at step 0; the
    ``execute`` action feedback when it is absent) and ``ground_truth_state`` (the truth,
    split at step 0, resets without steps dropped). Executions and truths are matched to
    the executed plans in order.

    Parameters
    ----------
    path : path-like
        The bag directory.
    runs : int, optional
        Monte-Carlo runs (default: run_info's, else 200).
    progress : bool, optional

    Returns
    -------
    RunRecord

    Raises
    ------
    og_planner.bag.BagError
        Missing, empty, corrupt or foreign bag, or an unfinished one with nothing to
        recover (an unfinished MCAP recording with complete chunks is repaired in place
        by :func:`og_planner.bag_recovery.recovery_note` — the original moved to
        ``<bag>.unfinished`` — and the report notes it).
    ReportError
        A readable bag without plans, or with a bad run_info / plan message.
    """
    from og_planner.bag import messages_by_topic  # noqa: PLC0415
    from og_planner.bag.recovery import recovery_note  # noqa: PLC0415
    from og_planner.conversions import trajectory_from_msg  # noqa: PLC0415

    bag = Path(path)
    recovered = recovery_note(bag)  # an unfinished (killed) recording is repaired first
    by_topic = messages_by_topic(bag)
    total = sum(len(v) for v in by_topic.values())
    if total == 0:
        raise ReportError(f'empty bag {bag}: no messages recorded '
                          f'(topics: {", ".join(sorted(by_topic)) or "none"})')
    plan_topic = _topic(by_topic, 'planned_trajectory')
    if plan_topic is None or not by_topic[plan_topic]:
        raise ReportError(f'no planned_trajectory messages in {bag}: not a recording of an '
                          f'og-demo run (topics: {", ".join(sorted(by_topic))})')
    notes: List[str] = [recovered] if recovered else []
    info_topic = _topic(by_topic, RUN_INFO_TOPIC)
    info: Dict[str, Any] = {}
    if info_topic is not None and by_topic[info_topic]:
        info = parse_run_info(str(by_topic[info_topic][-1].message.data))
    else:
        notes.append('no run_info record in the bag: scenario from the problem, seeds, '
                     'Monte-Carlo runs and LQR weights are defaults, solver statistics '
                     'unknown')

    # A latched plan can be delivered twice (a transient-local subscription that re-matches
    # under load gets the history again): the same sample has the same header stamp.
    by_topic[plan_topic] = _unique_samples(by_topic[plan_topic])
    parsed = []
    for i, msg in enumerate(by_topic[plan_topic]):
        try:
            parsed.append(trajectory_from_msg(msg.message))
        except ProblemError as exc:
            raise ReportError(f'planned_trajectory message {i} in {bag} is malformed: '
                              f'{exc}') from None
    problem = parsed[0][0]
    info_plans = list(info.get('plans') or [])
    if info_plans and len(info_plans) != len(parsed):
        notes.append(f'run_info lists {len(info_plans)} plans but the bag has {len(parsed)} '
                     'planned_trajectory messages: plan statistics matched by objective')
    plans: List[PlanRecord] = []
    for i, ((prob, states, covs, controls), bm) in enumerate(zip(parsed, by_topic[plan_topic])):
        objective = str(bm.message.objective)
        meta: Mapping[str, Any] = {}
        if info_plans and len(info_plans) == len(parsed):
            meta = info_plans[i]
        elif info_plans:
            meta = next((p for p in info_plans if p.get('objective') == objective), {})
        label = str(meta.get('label') or objective or f'plan{i}')
        value = meta.get('objective_value')
        p = PlanRecord(
            label=label, objective=objective, measure=str(bm.message.og_measure),
            status=str(meta.get('status', 'unknown')), iterations=meta.get('iterations'),
            solve_time=meta.get('solve_time'), states=states, controls=controls,
            covariances=covs, objective_value=float('nan') if value is None else float(value),
            message=str(meta.get('message', '')))
        p.execution_seed = meta.get('execution_seed', info.get('execution_seed'))
        p.executed_message = str(meta.get('execution_message', ''))
        if prob.to_dict() != problem.to_dict():
            p.notes.append('its problem differs from the first plan\'s; the report uses the '
                           'first plan\'s problem for the Monte Carlo of every plan')
        plans.append(p)
    labels = [p.label for p in plans]
    for lab in set(labels):
        if labels.count(lab) > 1:
            notes.append(f'{labels.count(lab)} plans labelled {lab!r}')

    # Executions (executed_belief, else the action feedback with the plan's prior).
    executions: List[List[Tuple[int, np.ndarray, np.ndarray]]] = []
    source = ''
    belief_topic = _topic(by_topic, 'executed_belief')
    feedback_topic = _topic(by_topic, 'execute/_action/feedback')
    if belief_topic and by_topic[belief_topic]:
        executions = _episodes([_belief(m.message) for m in by_topic[belief_topic]], 0)
        source = f'ROS execution ({belief_topic})'
    elif feedback_topic and by_topic[feedback_topic]:
        executions = _episodes([_belief(m.message.feedback.estimate)
                                for m in by_topic[feedback_topic]], 1)
        source = f'ROS execution ({feedback_topic}; prior from the plan)'
    truths: List[List[Tuple[int, np.ndarray, np.ndarray]]] = []
    truth_topic = _topic(by_topic, 'ground_truth_state')
    if truth_topic and by_topic[truth_topic]:
        truths = [e for e in _episodes([_belief(m.message) for m in by_topic[truth_topic]], 0)
                  if len(e) > 1]
    if info_plans and len(info_plans) == len(plans):
        executed_plans = [p for p, meta in zip(plans, info_plans) if meta.get('executed', True)]
    else:
        executed_plans = list(plans)
    if executions and len(executions) != len(executed_plans):
        notes.append(f'{len(executions)} executions recorded for {len(executed_plans)} '
                     'executed plans: matched in order')
    for j, (p, ex) in enumerate(zip(executed_plans, executions)):
        steps = [s for s, _, _ in ex]
        means = [m for _, m, _ in ex]
        covs = [c for _, _, c in ex]
        if steps[0] == 1:  # feedback: prepend the plan's prior
            steps, means, covs = [0] + steps, [p.states[0]] + means, [p.covariances[0]] + covs
        if steps != list(range(len(steps))):
            p.notes.append(f'execution steps {steps} are not 0..k in order')
        p.executed_means, p.executed_covariances = np.array(means), np.array(covs)
        p.executed_source = source
        if len(steps) - 1 < len(p.controls):
            p.notes.append(f'execution stopped after {len(steps) - 1} of {len(p.controls)} '
                           'steps')
        if np.max(np.abs(p.executed_means[0] - p.states[0])) > 1e-12 or \
                np.max(np.abs(p.executed_covariances[0] - p.covariances[0])) > 1e-12:
            p.notes.append('the execution\'s prior differs from the plan\'s x^p_0, P+_0: '
                           'the matching of executions to plans may be off')
        if j < len(truths):
            p.truth = np.array([m for _, m, _ in truths[j]])

    mc = info.get('monte_carlo') or {}
    scenario = str(info.get('scenario') or problem.name or '')
    record = RunRecord(
        scenario=scenario, problem=problem, plans=plans,
        seeds={'execution': info.get('execution_seed'),
               'monte_carlo': int(mc.get('seed', 0))},
        monte_carlo_runs=int(runs if runs is not None else mc.get('runs', DEFAULT_RUNS)),
        lqr_state_weight=[float(v) for v in info.get('lqr_state_weight',
                                                    DEFAULT_LQR_STATE_WEIGHT)],
        lqr_control_weight=[float(v) for v in info.get('lqr_control_weight',
                                                      DEFAULT_LQR_CONTROL_WEIGHT)],
        source=f'bag {bag}', notes=notes)
    _run_monte_carlo(record, progress)
    return record


# ---------------------------------------------------------------------------------------
# Command lines
# ---------------------------------------------------------------------------------------

class _OneLineParser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr (exit code 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f'{self.prog}: error: {message} (see {self.prog} --help)\n')
        raise SystemExit(2)


def int_at_least(minimum: int):
    """An argparse ``type``: an integer ``>= minimum`` (a one-line error otherwise)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text!r} is not an integer') from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f'{value} < {minimum}')
        return value
    return parse


_positive_int = int_at_least(1)
_seed = int_at_least(0)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``og-report <bag> [-o OUT] [--runs N]``: the report of a recorded run.

    Returns
    -------
    int
        0 on success; 1 when the bag is missing, empty, unfinished, truncated, corrupt,
        foreign or holds no plan (one line on stderr saying which); 2 for bad arguments.
    """
    parser = _OneLineParser(prog='og-report', description='Rebuild summary.json, report.md and '
                            'the figures of an og-demo run from its bag (re-running the Monte '
                            'Carlo with the recorded seeds).')
    parser.add_argument('bag', type=Path, help='the bag directory (ros2 bag / recorder_node)')
    parser.add_argument('-o', '--output', type=Path, default=None,
                        help='output folder (default: <bag>_report next to the bag)')
    parser.add_argument('--runs', type=_positive_int, default=None,
                        help='Monte-Carlo runs per plan (default: the recorded run_info, '
                             f'else {DEFAULT_RUNS})')
    parser.add_argument('--progress', action=argparse.BooleanOptionalAction, default=None,
                        help='progress bars on stderr (default: when stderr is a terminal)')
    args = parser.parse_args(argv)
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    from og_planner.bag import BagError  # noqa: PLC0415

    try:
        record = record_from_bag(args.bag, runs=args.runs, progress=progress)
        for note in record.notes:
            if note.startswith('unfinished bag'):
                print(f'og-report: {note}', file=sys.stderr)
        out = args.output or args.bag.parent / f'{args.bag.name}_report'
        paths = write_report(record, out)
    except (BagError, ReportError, ProblemError, OSError) as exc:
        print(f'og-report: {" ".join(str(exc).split())}', file=sys.stderr)
        return 1
    except Exception as exc:  # never a traceback for a bad input
        print(f'og-report: cannot read {args.bag}: {type(exc).__name__}: '
              f'{" ".join(str(exc).split())}', file=sys.stderr)
        return 1
    print(paths['report'])
    return 0


def main_all(argv: Optional[Sequence[str]] = None) -> int:
    """``og-report-all [-o ROOT] [--runs N] [--seed S] [--scenario NAME ...]``.

    Returns
    -------
    int
        0 when every report was written (a claim that is not confirmed is a finding, not
        an error); 1 on failure (one line on stderr); 2 for bad arguments.
    """
    from og_planner.core.scenarios import SCENARIOS  # noqa: PLC0415

    parser = _OneLineParser(prog='og-report-all', description='Offline (no ROS): plan '
                            'initial / OG / T-LQG on every paper scenario, Monte-Carlo them '
                            'and write runs/<timestamp>/<scenario>/ reports plus a top-level '
                            'report.md with the verdicts on the paper\'s claims.')
    parser.add_argument('-o', '--output', type=Path, default=Path('runs'),
                        help='parent folder of the <timestamp> folder (default: runs)')
    parser.add_argument('--runs', type=_positive_int, default=DEFAULT_RUNS,
                        help=f'Monte-Carlo runs per plan (default {DEFAULT_RUNS})')
    parser.add_argument('--seed', type=_seed, default=0,
                        help='Monte-Carlo seed: run i is reset with seed + i (default 0)')
    parser.add_argument('--execution-seed', type=_seed, default=0,
                        help='reset seed of the one replayed execution per plan (og-demo '
                             '--seed; default 0)')
    parser.add_argument('--scenario', nargs='+', default=None, metavar='NAME',
                        help=f'scenarios (default: all of {", ".join(SCENARIOS)})')
    parser.add_argument('--progress', action=argparse.BooleanOptionalAction, default=None,
                        help='progress bars on stderr (default: when stderr is a terminal)')
    args = parser.parse_args(argv)
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    try:
        root = report_all(args.output, runs=args.runs, seed=args.seed,
                          execution_seed=args.execution_seed, scenarios=args.scenario,
                          progress=progress)
    except (ProblemError, ReportError, OSError) as exc:
        print(f'og-report-all: {" ".join(str(exc).split())}', file=sys.stderr)
        return 1
    print(root / 'report.md')
    return 0


if __name__ == '__main__':
    sys.exit(main())
