"""The data of a report: the plans of a run and what became of them.

:class:`PlanRecord` (one plan: solver statistics, planned states / controls / ``P^+``, the
filter its promise assumes, the executed beliefs, the truth, the Monte Carlo per filter)
and :class:`RunRecord` (scenario, problem, seeds, settings, plans, the filters to execute
with) are plain data; :func:`run_monte_carlo` fills in the Monte Carlo of every plan of a
record with every filter (:func:`plan_filters`), the verdict "promise kept"
(:func:`og_planner.core.evaluation.promise.promise_verdict`) of each and, with
``RunRecord.seed_blocks``, its check against independent seed blocks
(:mod:`og_planner.core.evaluation.seed_blocks`), advancing a progress bar over the cells
(:func:`cell_bar`); :class:`ExecutionRecord` is
one recorded execution of a plan (its events, the revisions it followed, the planned
covariance in force at each step). Made by
:mod:`og_planner.report.bag_matching` (from a
bag) or :mod:`og_planner.report.experiments` (offline), read by
:mod:`og_planner.report.summary`.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.models.errors import ProblemError
from og_planner.core.planning.feedback import DEFAULT_LQR_CONTROL_WEIGHT, DEFAULT_LQR_STATE_WEIGHT
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, MonteCarloResult, monte_carlo
from og_planner.core.evaluation.seed_blocks import SeedBlockCheck, check_seed_blocks
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning.mirror import mirror_line
from og_planner.core.evaluation.promise import PromiseVerdict, promise_verdict
from og_planner.core.execution.replan_policy import ReplanPolicy

__all__ = ['CONDITIONAL_PLANS', 'EXECUTION_FILTERS', 'EXECUTION_OUTCOMES', 'ExecutionRecord',
           'FILTER_TITLES',
           'PAPER_LABELS', 'PLAN_ORDER', 'PlanRecord', 'REPLAN_POLICIES', 'ReportError',
           'RunRecord', 'TITLES', 'cell_bar', 'count_cells', 'plan_filters', 'replan_filters',
           'run_monte_carlo', 'run_replanning_monte_carlo']

#: The plans of a run, in the order of the tables: (label, objective, measure).
PLAN_ORDER: Tuple[Tuple[str, str, str], ...] = (
    ('initial', 'initial', ''), ('og', 'og', 'condition_number'), ('tlqg', 'tlqg', ''),
    ('lin_aware', 'lin_aware', ''), ('mirror_aware', 'mirror_aware', ''))
#: Plans made only where their model applies: label -> the test (``mirror_aware``: where
#: range beacons on a line leave a mirror hypothesis, :func:`~og_planner.core.planning.
#: mirror.mirror_line`).
CONDITIONAL_PLANS: Dict[str, Callable[[PlanningProblem], bool]] = {
    'mirror_aware': lambda problem: mirror_line(problem)[0] is not None,
}

#: The paper's three plans (the claims concern these, executed with the EKF).
PAPER_LABELS: Tuple[str, ...] = ('initial', 'og', 'tlqg')

#: Display names of the plan labels.
TITLES = {'initial': 'initial path', 'og': 'OG (condition number)', 'tlqg': 'T-LQG',
          'sfim': 'SFIM', 'lin_aware': 'lin-aware (SLR)',
          'mirror_aware': 'mirror-aware'}

#: Filters every plan is executed with in the Monte Carlo (plus the plan's own filter).
EXECUTION_FILTERS: Tuple[str, ...] = ('ekf', 'iekf')

#: The replanning modes a report can execute each plan with (besides ``off``, the Monte
#: Carlo of :func:`run_monte_carlo`): name -> policy (:mod:`og_planner.core.execution.replanning`).
REPLAN_POLICIES: Dict[str, ReplanPolicy] = {
    'deviation': ReplanPolicy(mode='deviation'),
    'every step': ReplanPolicy(mode='every', period=1, min_remaining=1),
    # as before issue 22: every successful replan followed, an out-of-reach goal refused
    'deviation-always': ReplanPolicy(mode='deviation', accept='always', relax_goal=False),
}

#: Display names of the filter models.
FILTER_TITLES = {'ekf': 'EKF', 'iekf': 'IEKF', 'slr': 'SLR', 'gsf': 'GSF', 'pf': 'PF'}


#: The final events of an execution (``ExecutionEvent.event``), then what the report
#: says without one: ``unfinished`` (events, but no final one: the tracker or the
#: recording stopped first), ``unknown`` (no events: a bag matched by order).
EXECUTION_OUTCOMES: Tuple[str, ...] = ('succeeded', 'failed', 'aborted', 'canceled',
                                       'unfinished', 'unknown')


class ReportError(ValueError):
    """A report that cannot be made (bag without plans, bad run_info); one-line message."""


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
    filter : str
        The filter model the planned ``P^+`` (the plan's promise) assumes: ``ekf``,
        ``iekf`` or ``slr`` (``slr`` for ``lin_aware``; ``ekf`` for the paper's plans).
    executed_means, executed_covariances : ndarray or None
        The executed beliefs ``x̂_t, P_t`` (``t = 0..k``, ``k <= K``).
    executed_filter : str
        The filter of that execution (the tracker's; ``ekf`` in bags before the option).
    executed_source : str
        Where they come from (``ROS execution``, ``offline replay``, ...).
    executed_message : str
        The execution's outcome message.
    truth : ndarray or None
        True states ``x_t`` of that execution.
    execution_seed : int or None
        The robot's reset seed of that execution.
    monte_carlo : MonteCarloResult or None
        The Monte Carlo with the EKF (the paper's execution; the table and the claims).
    executions : dict
        ``{filter: MonteCarloResult}``: the Monte Carlo with each filter (``ekf`` is
        :attr:`monte_carlo`).
    verdicts : dict
        ``{filter: PromiseVerdict}``: promise kept? for each of :attr:`executions`.
    replanned : dict
        ``{mode: {filter: MonteCarloResult}}``: the Monte Carlo with each filter of
        :func:`replan_filters`, replanning per :data:`REPLAN_POLICIES` ``[mode]``
        (:func:`run_replanning_monte_carlo`).
    replan_verdicts : dict
        ``{mode: {filter: PromiseVerdict}}``: promise kept? for each of :attr:`replanned`
        (against the plan's own promise, its planned ``P⁺``).
    seed_checks : dict
        ``{filter: SeedBlockCheck}``: each of :attr:`executions` against
        :attr:`RunRecord.seed_blocks` further independent seed blocks
        (:func:`og_planner.core.evaluation.seed_blocks.check_seed_blocks`); empty without.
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
    filter: str = 'ekf'
    executed_means: Optional[np.ndarray] = None
    executed_covariances: Optional[np.ndarray] = None
    executed_filter: str = 'ekf'
    executed_source: str = ''
    executed_message: str = ''
    truth: Optional[np.ndarray] = None
    execution_seed: Optional[int] = None
    monte_carlo: Optional[MonteCarloResult] = None
    executions: Dict[str, MonteCarloResult] = field(default_factory=dict)
    verdicts: Dict[str, PromiseVerdict] = field(default_factory=dict)
    replanned: Dict[str, Dict[str, MonteCarloResult]] = field(default_factory=dict)
    replan_verdicts: Dict[str, Dict[str, PromiseVerdict]] = field(default_factory=dict)
    seed_checks: Dict[str, SeedBlockCheck] = field(default_factory=dict)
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
class ExecutionRecord:
    """One recorded execution of a plan (plain data).

    Attributes
    ----------
    plan_index : int or None
        Index of its plan in :attr:`RunRecord.plans` (``None``: the plan is not in the bag).
    execution_id : str
        ``ExecutionEvent.execution_id`` (the Execute goal's id); ``''`` when matched by order.
    plan_id : str
        The plan's ``BeliefTrajectory.plan_id`` (``''`` in bags before plan identity).
    matched : str
        ``identity`` (by its ``execution_events``) or ``order`` (old bags).
    outcome : str
        One of :data:`EXECUTION_OUTCOMES`.
    message : str
        The final event's message.
    source : str
        Where the beliefs come from (``ROS execution (/executed_belief)``, ...).
    filter : str
        The filter of the execution.
    steps : list of int
        The execution step of each belief.
    means, covariances : ndarray or None
        The executed beliefs ``x̂_t, P_t`` (one per entry of :attr:`steps`).
    planned_covariances : ndarray or None
        The planned ``P⁺_t`` in force at each executed step: that of the revision whose
        ``start_step`` is the latest ``<= t`` (revision 0 from step 0); NaN where no
        recorded trajectory covers the step.
    revision_in_force : list of int
        The revision in force at each executed step.
    revisions : list of dict
        The revisions followed: ``revision``, ``start_step``, ``recorded`` (its
        trajectory is in the bag), ``reason``.
    replans : list of dict
        Replan attempts from the events: ``step``, ``revision`` (the new one; for a
        failed replan the one in force), ``ok`` (``replanned``) or not
        (``replan_failed``), ``reason``.
    truth : ndarray or None
        True states of the execution.
    start_ns : int or None
        Time of its ``started`` event [ns].
    notes : list of str
    """

    plan_index: Optional[int]
    execution_id: str = ''
    plan_id: str = ''
    matched: str = 'order'
    outcome: str = 'unknown'
    message: str = ''
    source: str = ''
    filter: str = 'ekf'
    steps: List[int] = field(default_factory=list)
    means: Optional[np.ndarray] = None
    covariances: Optional[np.ndarray] = None
    planned_covariances: Optional[np.ndarray] = None
    revision_in_force: List[int] = field(default_factory=list)
    revisions: List[Dict[str, Any]] = field(default_factory=list)
    replans: List[Dict[str, Any]] = field(default_factory=list)
    truth: Optional[np.ndarray] = None
    start_ns: Optional[int] = None
    notes: List[str] = field(default_factory=list)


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
    filters : tuple of str
        Filters every plan is executed with in the Monte Carlo (default
        :data:`EXECUTION_FILTERS`; each plan also with its own, :func:`plan_filters`).
    executions : list of ExecutionRecord
        The recorded executions (a bag's), in the order they started; the first of each
        plan is also that plan's ``executed_*``.
    replan_modes : tuple of str
        Keys of :data:`REPLAN_POLICIES` each plan is also executed with
        (:func:`run_replanning_monte_carlo`; default none).
    seed_blocks : int
        Further independent seed blocks each Monte Carlo of :func:`run_monte_carlo` is
        checked against (:attr:`PlanRecord.seed_checks`; default 0: none).
    replan_filters : tuple of str or None
        The filters each plan is executed with replanning (:func:`replan_filters`; default
        None: every filter of :func:`plan_filters`).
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
    filters: Tuple[str, ...] = EXECUTION_FILTERS
    executions: List[ExecutionRecord] = field(default_factory=list)
    replan_modes: Tuple[str, ...] = ()
    seed_blocks: int = 0
    replan_filters: Optional[Tuple[str, ...]] = None


def plan_filters(record: RunRecord, plan: PlanRecord) -> List[str]:
    """Return the filters ``plan`` is executed with: ``record.filters``, then the plan's own."""
    out = list(dict.fromkeys(record.filters))
    return out + ([plan.filter] if plan.filter not in out else [])


def replan_filters(record: RunRecord, plan: PlanRecord) -> List[str]:
    """Return the filters ``plan`` is executed with replanning (:func:`run_replanning_monte_carlo`).

    Every filter of :func:`plan_filters`, or with ``record.replan_filters`` only those of
    them it names and the plan's own (a cheaper report: each replanning Monte Carlo costs a
    solve per replan).
    """
    chosen = record.replan_filters
    return [f for f in plan_filters(record, plan)
            if chosen is None or f in chosen or f == plan.filter]


def count_cells(record: RunRecord, replanning: bool = True) -> int:
    """Return the Monte Carlos of a record: plans (with finite covariances) × filters.

    With ``replanning`` also plans × :func:`replan_filters` × each of
    ``record.replan_modes`` (:func:`run_replanning_monte_carlo`).
    """
    plans = [p for p in record.plans if np.all(np.isfinite(p.covariances))]
    modes = len(record.replan_modes) if replanning else 0
    return sum(len(plan_filters(record, p)) + modes * len(replan_filters(record, p))
               for p in plans)


def cell_bar(record: RunRecord, progress: bool, replanning: bool = True):
    """Return the tqdm progress bar over the cells of :func:`count_cells` (on stderr).

    Disabled unless ``progress``; the per-run bars of each Monte Carlo
    (:func:`~og_planner.core.evaluation.monte_carlo.monte_carlo`) go below it.
    """
    from tqdm import tqdm  # only for the progress bar

    return tqdm(total=count_cells(record, replanning), unit='cell', file=sys.stderr,
                desc=f'{record.scenario or "problem"}: plans × filters',
                disable=not progress, leave=True)


def _settings(record: RunRecord, execution: ExecutionSettings) -> MonteCarloSettings:
    return MonteCarloSettings(runs=record.monte_carlo_runs,
                              seed=int(record.seeds.get('monte_carlo') or 0),
                              execution=execution)


def run_monte_carlo(record: RunRecord, progress: bool, bar: Any = None) -> None:
    """Run the Monte Carlo of every plan of ``record`` with every filter, in place.

    Each plan is executed with each of :func:`plan_filters` (the same seeds: common random
    numbers) into :attr:`PlanRecord.executions`, judged against its promise into
    :attr:`PlanRecord.verdicts`; the EKF one is also :attr:`PlanRecord.monte_carlo`. With
    ``record.seed_blocks`` ``B >= 1`` each is checked against ``B`` further independent
    blocks of the same runs (:func:`~og_planner.core.evaluation.seed_blocks.check_seed_blocks`)
    into :attr:`PlanRecord.seed_checks`. The wall time goes to
    ``record.timing['monte_carlo']`` (the blocks' to ``record.timing['seed_blocks']``); a
    plan without finite covariances gets a note. ``bar``: a progress bar over the cells
    to advance (default: :func:`cell_bar` of these cells alone, shown when ``progress``).
    """
    t0 = time.perf_counter()
    blocks_time = 0.0
    own = bar is None
    bar = cell_bar(record, progress, replanning=False) if own else bar
    try:
        for p in record.plans:
            if not np.all(np.isfinite(p.covariances)):
                p.notes.append('no Monte Carlo: the plan has no finite covariances')
                continue
            for flt in plan_filters(record, p):
                label = f'{record.scenario or "problem"} {p.label}/{flt}'
                bar.set_postfix_str(f'{p.label}/{flt}', refresh=False)
                settings = _settings(record, ExecutionSettings(
                    lqr_state_weight=record.lqr_state_weight,
                    lqr_control_weight=record.lqr_control_weight, filter=flt))
                mc = monte_carlo(record.problem, p.states, p.controls, p.covariances,
                                 settings, progress=progress, label=label)
                p.executions[flt] = mc
                try:
                    p.verdicts[flt] = promise_verdict(mc, label=p.label, objective=p.objective)
                except ProblemError as exc:
                    p.notes.append(f'no promise verdict with the {flt} executions: {exc}')
                if record.seed_blocks:
                    try:
                        p.seed_checks[flt] = check_seed_blocks(
                            record.problem, p.states, p.controls, p.covariances, settings,
                            record.seed_blocks, main=mc, progress=progress, label=label)
                        blocks_time += p.seed_checks[flt].elapsed
                    except ProblemError as exc:
                        p.notes.append(f'no seed-block check of the {flt} executions: {exc}')
                bar.update(1)
            p.monte_carlo = p.executions.get('ekf')
    finally:
        if own:
            bar.close()
    record.timing['monte_carlo'] = time.perf_counter() - t0 - blocks_time
    if record.seed_blocks:
        record.timing['seed_blocks'] = blocks_time


def run_replanning_monte_carlo(record: RunRecord, progress: bool, bar: Any = None) -> None:
    """Run the Monte Carlo of every plan with replanning, for each of ``record.replan_modes``.

    Each plan is executed with each filter of :func:`replan_filters` (``record.filters``
    and the plan's own, unless ``record.replan_filters`` names fewer), the same seeds as
    :func:`run_monte_carlo` (common random numbers),
    replanning with the plan's objective per :data:`REPLAN_POLICIES`, into
    :attr:`PlanRecord.replanned` ``[mode][filter]``, judged against the plan's promise into
    :attr:`PlanRecord.replan_verdicts`. The wall time goes to
    ``record.timing['replanning']``. A Monte Carlo that cannot run (every run diverged)
    gets a note. ``bar``: a progress bar over the cells to advance (:func:`cell_bar`;
    default none). Not checked against seed blocks (a replanning Monte Carlo costs a solve
    per replan: ``B`` more of them would multiply the report's longest part).

    Raises
    ------
    ReportError
        A mode that is not a key of :data:`REPLAN_POLICIES`.
    """
    t0 = time.perf_counter()
    for mode in record.replan_modes:
        if mode not in REPLAN_POLICIES:
            raise ReportError(f'replan_modes: unknown mode {mode!r}; expected one of '
                              f'{tuple(REPLAN_POLICIES)}')
    if not record.replan_modes:
        return
    for p in record.plans:
        if not np.all(np.isfinite(p.covariances)):
            continue
        for mode in record.replan_modes:
            for flt in replan_filters(record, p):
                cell = f'{p.label}/{flt}/replan {mode}'
                if bar is not None:
                    bar.set_postfix_str(cell, refresh=False)
                try:
                    mc = monte_carlo(
                        record.problem, p.states, p.controls, p.covariances,
                        _settings(record, ExecutionSettings(
                            lqr_state_weight=record.lqr_state_weight,
                            lqr_control_weight=record.lqr_control_weight, filter=flt,
                            objective=p.objective, measure=p.measure or None,
                            replan=REPLAN_POLICIES[mode])), progress=progress,
                        label=f'{record.scenario or "problem"} {cell}')
                    p.replanned.setdefault(mode, {})[flt] = mc
                except ProblemError as exc:
                    p.notes.append(f'no Monte Carlo with the {flt} and replanning ({mode}): '
                                   f'{exc}')
                else:
                    try:
                        p.replan_verdicts.setdefault(mode, {})[flt] = promise_verdict(
                            mc, label=p.label, objective=p.objective)
                    except ProblemError as exc:
                        p.notes.append(f'no promise verdict with the {flt} and replanning '
                                       f'({mode}): {exc}')
                if bar is not None:
                    bar.update(1)
    record.timing['replanning'] = time.perf_counter() - t0
