"""The summary of a run: every number of a report as JSON-able data (``summary.json``).

:func:`summarize` turns a :class:`~og_planner.report.records.RunRecord` into plain data:
per plan the planned states, controls, covariances, traces and 1-σ ellipses, the filter
its promise assumes, the executed beliefs (and their filter), the truth, the check of a ROS
execution against its offline replay, the Monte-Carlo statistics per filter; the report's
table rows, the promise verdicts (:func:`promise_rows`: per plan and filter, executed
``Σ tr MSE`` against the planned ``Σ tr P⁺``) and the claim verdicts. The figures
(:mod:`og_planner.report.figures`) and ``report.md`` (:mod:`og_planner.report.markdown`)
are made from this data alone. All sums are over ``t = 1..K`` (``t = 0`` is the shared
prior).
"""
from __future__ import annotations

import datetime as _dt
import math
from typing import Any, Dict, List, Mapping, Optional, Sequence

import numpy as np

from og_planner.core.estimation.filters import MULTIMODAL_FILTERS
from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.models.errors import ProblemError
from og_planner.core.evaluation.monte_carlo import executed_collisions, simulate_run
from og_planner.core.evaluation.promise import PROMISE_FACTOR, PromiseVerdict, promise_verdict
from og_planner.report.claims import CLAIM_METRICS, CLOSE_THRESHOLD, evaluate_claims
from og_planner.report.figures import (
    COLLISION_FIGURE,
    FIGURES,
    LANDMARK_DISC_RADIUS,
    REPLANNING_FIGURE,
)
from og_planner.report.records import FILTER_TITLES, TITLES, PlanRecord, RunRecord

__all__ = ['SUMMARY_FORMAT', 'SUMMARY_VERSION', 'best_execution', 'clean', 'collision_rows',
           'execution_rows', 'lowest_executed', 'promise_rows', 'promise_word',
           'replanning_rows', 'summarize', 'truth_collisions']

#: Summary format identifier and version (``summary.json``). Version 2 added
#: ``executions`` (every recorded execution, :func:`execution_rows`); every key of
#: version 1 is kept with its meaning (a plan's ``executed`` is its first execution), so
#: code reading version 1 reads version 2, and readers of version 2 take a missing
#: ``executions`` as none. Version 3 added the seed-block checks
#: (:class:`~og_planner.core.evaluation.seed_blocks.SeedBlockCheck` ``.to_dict()``): the
#: top-level ``seed_blocks`` (``B``, 0: none), per plan ``seed_blocks`` ``{filter: check}``,
#: ``mc_seed_blocks`` in the table rows (the EKF's), ``seed_blocks`` in the promise and
#: replanning rows (``None`` where unchecked); readers of version 2 read version 3.
#: A problem with obstacles (issue 18) adds, still version 3 (absent: no obstacles), the
#: top-level ``collisions`` (:func:`collision_rows`), the collision keys of each Monte
#: Carlo (``MonteCarloResult.summary``), of the promise rows (``PromiseVerdict.to_dict``)
#: and of the table rows (``mc_collision_*``), ``truth_collision_steps`` per plan and
#: ``collision_steps`` per execution row (:func:`truth_collisions`). Version 4 (issue 22)
#: executes every plan replanning with every filter: a plan's ``replanned`` became
#: ``{mode: {filter: summary}}`` (was ``{mode: summary}`` of the plan's own filter), the
#: ``replanning`` rows are per plan × filter × mode (``filter``: the executions', as before;
#: new ``plan_filter`` and the promise verdict of each cell, :func:`replanning_rows`), and
#: ``lowest_executed`` (:func:`lowest_executed`) is the lowest executed cell over every
#: mode; ``best_execution`` keeps its meaning (without replanning).
SUMMARY_FORMAT = 'og_planner/report-summary'
SUMMARY_VERSION = 4


def clean(value: Any) -> Any:
    """JSON-safe data: arrays to lists, non-finite floats to ``None``."""
    if isinstance(value, np.ndarray):
        return clean(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, Mapping):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean(v) for v in value]
    return value


def _ellipses(states: np.ndarray, covariances: np.ndarray) -> List[List[float]]:
    """``[x, y, semi_major, semi_minor, yaw]`` of the 1-σ position ellipse per step.

    Steps without a finite mean and position covariance (a refused plan's) have none.
    """
    from og_planner.core.models.geometry import covariance_ellipse

    out = []
    for x, cov in zip(np.asarray(states, dtype=float), np.asarray(covariances, dtype=float)):
        if not (np.all(np.isfinite(x[:2])) and np.all(np.isfinite(cov[:2, :2]))):
            continue
        a, b, yaw = covariance_ellipse(cov[:2, :2], 1.0)
        out.append([float(x[0]), float(x[1]), a, b, yaw])
    return out


def _plan_row(p: PlanRecord) -> Dict[str, Any]:
    """Return the report-table numbers of one plan."""
    mc = p.monte_carlo
    row: Dict[str, Any] = {
        'label': p.label, 'title': TITLES.get(p.label, p.label), 'status': p.status,
        'iterations': p.iterations, 'solve_time': p.solve_time, 'filter': p.filter,
        'sum_planned_trace': p.sum_planned_trace,
        'sum_executed_trace': None, 'executed_steps': None,
        'mc_sum_mse_trace': None, 'mc_sum_mse_trace_band': None,
        'mc_sum_mean_P_trace': None, 'ratio': None, 'mean_nees_min': None,
        'mean_nees_max': None, 'mean_nees_avg': None, 'nees_band': None,
        'nees_outside_steps': None, 'singular_steps': None, 'runs': None,
        'mc_seed_blocks': _check(p, 'ekf'),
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
        if mc.has_obstacles:
            row.update({'mc_collision_fraction': mc.collision_fraction,
                        'mc_collision_interval': list(mc.collision_interval),
                        'mc_collision_verdict': mc.collision_verdict,
                        'collision_probability': mc.collision_probability})
    return row


def truth_collisions(problem: Any, truth: Any) -> Optional[List[int]]:
    """Return the steps ``t`` at which a recorded true trajectory is in collision.

    ``truth`` (k + 1, n_x): the ground truth of one execution (a bag's or the offline
    replay's). None when the problem has no obstacles or there is no truth
    (:func:`~og_planner.core.evaluation.monte_carlo.executed_collisions` of the one run).
    """
    omap = problem.obstacle_map()
    if omap.empty or truth is None or not len(truth):
        return None
    hit = executed_collisions(omap, np.asarray(truth, dtype=float)[None])[0]
    return [int(t) for t in np.flatnonzero(hit)]


def collision_rows(record: RunRecord) -> List[Dict[str, Any]]:
    """Return the executed collisions of every Monte Carlo (only with obstacles, else ``[]``).

    Per plan, each filter of :attr:`PlanRecord.executions` (mode ``off``), then each
    replanning mode and filter of :attr:`PlanRecord.replanned`. Each row:
    ``label``, ``title``, ``objective``, ``plan_filter``, ``filter``, ``filter_title``,
    ``mode``, ``runs`` (every run counts), ``collision_probability`` (``delta``),
    ``collision_fraction`` (the largest per-step fraction, ``t = 1..K``), ``collision_step``
    (its step), ``collision_interval`` (simultaneous 95 % Clopper-Pearson),
    ``collision_level``, ``collision_verdict`` (``confirmed`` / ``refuted`` /
    ``undecided``: is the collision fraction ``<= delta``?), ``runs_with_collision``,
    ``collision_fraction_per_step``
    (:class:`~og_planner.core.evaluation.monte_carlo.MonteCarloResult`).
    """
    if record.problem.obstacle_map().empty:
        return []
    rows: List[Dict[str, Any]] = []
    for p in record.plans:
        cells = [('off', flt, mc) for flt, mc in p.executions.items()]
        cells += [(mode, flt, mc) for mode, by_filter in p.replanned.items()
                  for flt, mc in by_filter.items()]
        for mode, flt, mc in cells:
            if not mc.has_obstacles:
                continue
            rows.append({'label': p.label, 'title': TITLES.get(p.label, p.label),
                         'objective': p.objective, 'plan_filter': p.filter, 'filter': flt,
                         'filter_title': FILTER_TITLES.get(flt, flt), 'mode': mode,
                         'runs': int(mc.runs), **mc.collision_summary()})
    return rows


def _check(p: PlanRecord, flt: str) -> Optional[Dict[str, Any]]:
    """Return the seed-block check of plan ``p`` executed with ``flt`` as data, or None."""
    check = p.seed_checks.get(flt)
    return check.to_dict() if check is not None else None


def promise_word(verdict: PromiseVerdict) -> str:
    """Name a promise verdict: ``kept surely``, ``kept`` or ``not kept``.

    ``kept surely``: the whole bootstrap interval of the ratio ≤ the factor; ``kept``: the
    ratio ≤ the factor.
    """
    return ('kept surely' if verdict.kept_surely else 'kept' if verdict.kept else 'not kept')


def promise_rows(record: RunRecord) -> List[Dict[str, Any]]:
    """Return the promise verdicts of every plan and filter (plan, then filter order).

    Each row: ``label``, ``title``, ``objective``, ``plan_filter`` (the filter the plan's
    promise assumes), ``filter`` (that of the executions), ``filter_title``,
    ``planned_sum_trace``, ``executed_sum_mse``, ``executed_interval``, ``ratio``,
    ``ratio_interval``, ``factor``, ``kept``, ``kept_surely``, ``verdict``
    (:func:`promise_word`), ``runs``, ``seed``, ``bootstrap_level``, ``seed_blocks``
    (the cell's seed-block check, ``SeedBlockCheck.to_dict()``, or ``None``),
    ``ambiguous_steps`` (the Monte Carlo's (run, step) pairs with an ambiguous belief: a
    second mode carried weight; 0 for one Gaussian) and ``ambiguous_runs`` (runs with one).
    """
    rows = []
    for p in record.plans:
        verdicts = dict(p.verdicts)
        if not verdicts and p.monte_carlo is not None and p.sum_planned_trace > 0:
            verdicts[p.monte_carlo.filter.name] = promise_verdict(
                p.monte_carlo, label=p.label, objective=p.objective)
        for flt, v in verdicts.items():
            row = v.to_dict()
            row.update({'title': TITLES.get(p.label, p.label), 'plan_filter': p.filter,
                        'filter_title': FILTER_TITLES.get(flt, flt),
                        'verdict': promise_word(v), 'seed_blocks': _check(p, flt)})
            mc = p.executions.get(flt)
            row['ambiguous_steps'] = int(mc.ambiguous_steps) if mc is not None else 0
            row['ambiguous_runs'] = (sum(1 for ver in mc.verdicts if ver.ambiguous_steps)
                                     if mc is not None else 0)
            rows.append(row)
    return rows


def replanning_rows(record: RunRecord) -> List[Dict[str, Any]]:
    """Return each plan executed with each filter without and with replanning.

    Only when ``record.replan_modes`` is not empty; in plan, then filter (as in
    :attr:`PlanRecord.executions`), then mode order (``off`` first). Each row: ``label``,
    ``title``, ``objective``, ``plan_filter`` (the filter the plan's promise assumes),
    ``filter`` (the executions'), ``filter_title``, ``mode`` (``off``: the Monte Carlo of
    :attr:`PlanRecord.executions` with that filter; else a key of
    :data:`~og_planner.report.records.REPLAN_POLICIES`, :attr:`PlanRecord.replanned`),
    ``policy``, ``runs``, ``seed``, ``executed_sum_mse``, ``executed_interval``,
    ``success_fraction``, ``within_sigma_fraction``, ``replans_per_run``,
    ``failed_replans``, ``attempted_replans``, ``accepted_replans``, ``rejected_replans``
    (predicted no better than continuing), ``replan_failure_kinds``,
    ``replan_latency_median`` [s], ``failure_reasons``, ``used_runs``, ``ambiguous_steps``
    ((run, step) pairs with an ambiguous belief), ``multimodal`` (the filter can hold more
    than one mode, :data:`~og_planner.core.estimation.filters.MULTIMODAL_FILTERS`),
    ``seed_blocks`` (the seed-block check of mode ``off``, else ``None``) and the cell's
    promise verdict against the plan's planned ``P⁺`` (``None`` where there is none):
    ``planned_sum_trace``, ``ratio``, ``ratio_interval``, ``factor``, ``kept``,
    ``kept_surely``, ``verdict`` (:func:`promise_word`).
    """
    rows: List[Dict[str, Any]] = []
    if not record.replan_modes:
        return rows
    for p in record.plans:
        for flt in p.executions:
            cells = [('off', p.executions[flt], p.verdicts.get(flt))] + [
                (m, p.replanned.get(m, {}).get(flt), p.replan_verdicts.get(m, {}).get(flt))
                for m in record.replan_modes]
            for mode, mc, verdict in cells:
                if mc is None:
                    continue
                rows.append(_replanning_row(p, flt, mode, mc, verdict))
    return rows


def _replanning_row(p: PlanRecord, flt: str, mode: str, mc: Any,
                    verdict: Optional[PromiseVerdict]) -> Dict[str, Any]:
    """Return one row of :func:`replanning_rows`."""
    s = mc.summary()
    v = verdict.to_dict() if verdict is not None else {}
    return {
        'label': p.label, 'title': TITLES.get(p.label, p.label),
        'objective': p.objective, 'plan_filter': p.filter, 'filter': flt,
        'filter_title': FILTER_TITLES.get(flt, flt), 'mode': mode,
        'policy': s['replan'], 'runs': mc.runs, 'seed': mc.seed,
        'used_runs': mc.used_runs,
        'executed_sum_mse': mc.sum_mse_trace,
        'executed_interval': list(mc.sum_mse_trace_band),
        'success_fraction': s['success_fraction'],
        'within_sigma_fraction': s['within_sigma_fraction'],
        'replans_per_run': s['replans_per_run'],
        'failed_replans': s['failed_replans'],
        'attempted_replans': s['attempted_replans'],
        'accepted_replans': s['accepted_replans'],
        'rejected_replans': s['rejected_replans'],
        'replan_failure_kinds': s['replan_failure_kinds'],
        'replan_latency_median': s['replan_latency_median'],
        'failure_reasons': s['failure_reasons'],
        'ambiguous_steps': int(mc.ambiguous_steps),
        'multimodal': flt in MULTIMODAL_FILTERS,
        'seed_blocks': _check(p, flt) if mode == 'off' else None,
        'planned_sum_trace': v.get('planned_sum_trace', p.sum_planned_trace),
        'ratio': v.get('ratio'), 'ratio_interval': v.get('ratio_interval'),
        'factor': v.get('factor'), 'kept': v.get('kept'), 'kept_surely': v.get('kept_surely'),
        'verdict': promise_word(verdict) if verdict is not None else None}


def lowest_executed(promise: Sequence[Mapping[str, Any]],
                    replanning: Sequence[Mapping[str, Any]]) -> Optional[Dict[str, Any]]:
    """Return the cell with the lowest executed ``Σ tr MSE`` over every plan, filter and mode.

    ``promise``: :func:`promise_rows` (the executions without replanning, given ``mode``
    ``off``); ``replanning``: :func:`replanning_rows` (their rows of a mode other than
    ``off``). The row says which ``mode``, and whether the cell kept its plan's promise
    (``kept``, ``kept_surely``, ``verdict``); None without a finite cell.
    """
    cells = [{**r, 'mode': 'off'} for r in promise]
    cells += [dict(r) for r in replanning if r['mode'] != 'off' and r.get('ratio') is not None]
    return best_execution(cells)


def best_execution(rows: List[Mapping[str, Any]]) -> Optional[Dict[str, Any]]:
    """Return the :func:`promise_rows` row with the lowest executed ``Σ tr MSE`` (or None)."""
    finite = [r for r in rows if r.get('executed_sum_mse') is not None
              and math.isfinite(float(r['executed_sum_mse']))]
    return dict(min(finite, key=lambda r: float(r['executed_sum_mse']))) if finite else None


def _replay_check(record: RunRecord, p: PlanRecord) -> Optional[Dict[str, Any]]:
    """Compare the executed beliefs with the offline replay of the same seed."""
    if p.executed_means is None or p.execution_seed is None or p.executed_source.startswith(
            'offline'):
        return None
    try:
        run = simulate_run(record.problem, p.states, p.controls, p.covariances,
                           ExecutionSettings(lqr_state_weight=record.lqr_state_weight,
                                             lqr_control_weight=record.lqr_control_weight,
                                             filter=p.executed_filter), seed=int(p.execution_seed))
    except ProblemError as exc:
        return {'seed': int(p.execution_seed), 'error': str(exc)}
    k = min(len(p.executed_means), len(run.estimates))
    dm = float(np.max(np.abs(np.asarray(p.executed_means)[:k] - run.estimates[:k])))
    dcov = float(np.max(np.abs(np.asarray(p.executed_covariances)[:k] - run.covariances[:k])))
    out = {'seed': int(p.execution_seed), 'filter': p.executed_filter, 'steps': k - 1,
           'max_abs_mean_diff': dm,
           'max_abs_cov_diff': dcov}
    if p.truth is not None:
        kt = min(len(p.truth), len(run.true_states))
        out['max_abs_truth_diff'] = float(np.max(np.abs(
            np.asarray(p.truth)[:kt] - run.true_states[:kt])))
    return out


def _trace(covariances: Optional[np.ndarray]) -> Optional[np.ndarray]:
    if covariances is None or not len(covariances):
        return None
    return np.trace(np.asarray(covariances, dtype=float), axis1=1, axis2=2)


def execution_rows(record: RunRecord) -> List[Dict[str, Any]]:
    """Return every recorded execution of ``record`` as plain data, in the order they started.

    Each row: ``index``, ``execution_id``, ``plan`` (label, ``None`` when the plan is not in
    the bag), ``plan_title``, ``plan_index``, ``plan_id``, ``matched`` (``identity`` or
    ``order``), ``outcome``, ``message``, ``source``, ``filter``, ``steps`` (``k``),
    ``step_numbers``, ``start_ns``, ``revisions`` (followed: ``revision``, ``start_step``,
    ``recorded``, ``reason``), ``revisions_followed`` (the revision numbers in force, in
    order), ``replans`` (``step``, ``revision`` — the new one, or for a failed replan the
    one the execution continued on —, ``ok``, ``reason``), ``means``,
    ``covariances``, ``executed_trace``, ``planned_trace`` (``tr P⁺_t`` of the revision in
    force at each step), ``revision_in_force``, ``sum_executed_trace`` and
    ``sum_planned_trace`` (over the executed steps ``t >= 1``; ``None`` when a step has
    no recorded planned covariance), ``ratio``, ``truth``, ``notes``; with obstacles
    ``collision_steps`` (the rows of ``truth`` in collision, :func:`truth_collisions`;
    ``None`` without a recorded truth).
    """
    obstacles = not record.problem.obstacle_map().empty
    rows = []
    for i, ex in enumerate(record.executions):
        p = record.plans[ex.plan_index] if ex.plan_index is not None else None
        executed = _trace(ex.covariances)
        planned = _trace(ex.planned_covariances)
        steps = np.asarray(ex.steps, dtype=int)
        later = steps >= 1
        sum_ex = float(executed[later].sum()) if executed is not None else None
        if planned is None and p is not None and executed is not None:
            # Matched by order (no identity): the plan itself is in force at every step.
            planned = np.array([p.planned_trace[t] if t < len(p.planned_trace) else np.nan
                                for t in steps])
        sum_pl = float(planned[later].sum()) if planned is not None else None
        in_force = list(ex.revision_in_force) or ([0] * len(ex.steps) if p is not None else [])
        rows.append({
            'index': i, 'execution_id': ex.execution_id, 'plan': p.label if p else None,
            'plan_title': TITLES.get(p.label, p.label) if p else None,
            'plan_index': ex.plan_index, 'plan_id': ex.plan_id, 'matched': ex.matched,
            'outcome': ex.outcome, 'message': ex.message, 'source': ex.source,
            'filter': ex.filter, 'steps': max(0, len(ex.steps) - 1),
            'step_numbers': list(ex.steps), 'start_ns': ex.start_ns,
            'revisions': [dict(r) for r in ex.revisions]
            or ([{'revision': 0, 'start_step': 0, 'recorded': True, 'reason': ''}]
                if p is not None else []),
            'revisions_followed': list(dict.fromkeys(in_force)),
            'replans': [dict(r) for r in ex.replans],
            'means': ex.means, 'covariances': ex.covariances,
            'executed_trace': executed, 'planned_trace': planned,
            'revision_in_force': in_force,
            'sum_executed_trace': sum_ex, 'sum_planned_trace': sum_pl,
            'ratio': (sum_ex / sum_pl if sum_ex is not None and sum_pl and math.isfinite(sum_pl)
                      else None),
            'truth': ex.truth, 'notes': list(ex.notes)})
        if obstacles:
            rows[-1]['collision_steps'] = truth_collisions(record.problem, ex.truth)
    return rows


def summarize(record: RunRecord) -> Dict[str, Any]:
    """Everything numeric of a report, as JSON-able data (the content of ``summary.json``).

    Parameters
    ----------
    record : RunRecord

    Returns
    -------
    dict
        ``scenario``, ``problem``, settings, ``plans`` (per plan: planned states, controls,
        covariances, traces, 1-σ ellipses, ``filter`` (what the promise assumes), the
        executed beliefs and traces (with their ``filter``), the truth, the replay check,
        the Monte-Carlo statistics with the EKF (``monte_carlo``) and with every filter
        (``executions``), the ``promise`` verdicts, the Monte Carlos with replanning per
        mode and filter (``replanned``), the ``seed_blocks`` checks per filter),
        ``seed_blocks`` (``B``), ``table`` (the report's rows, EKF executions), ``promise``
        (:func:`promise_rows`), ``best_execution`` (:func:`best_execution`: without
        replanning), ``replanning`` (:func:`replanning_rows`), ``lowest_executed``
        (:func:`lowest_executed`: over every mode), ``filters``, ``claims`` (verdicts on the
        planned and the EKF Monte-Carlo sums of the paper's three plans) and ``executions``
        (every recorded execution, :func:`execution_rows`; since version 2); with obstacles
        ``collisions`` (:func:`collision_rows`) and the collision figure.
    """
    problem = record.problem
    plans = []
    rows = []
    promise = promise_rows(record)
    replanning = replanning_rows(record)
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
            'filter': p.filter,
            'executions': {flt: mc.summary() for flt, mc in p.executions.items()},
            'promise': [r for r in promise if r['label'] == p.label],
            'replanned': {mode: {flt: mc.summary() for flt, mc in by_filter.items()}
                          for mode, by_filter in p.replanned.items()},
            'seed_blocks': {flt: c.to_dict() for flt, c in p.seed_checks.items()},
            'notes': list(p.notes),
        }
        if p.executed_means is not None:
            ec = np.asarray(p.executed_covariances, dtype=float)
            entry['executed'] = {
                'source': p.executed_source, 'message': p.executed_message,
                'filter': p.executed_filter,
                'means': np.asarray(p.executed_means, dtype=float), 'covariances': ec,
                'trace': np.trace(ec, axis1=1, axis2=2),
                'sum_trace': float(np.trace(ec[1:], axis1=1, axis2=2).sum()),
                'steps': int(len(ec) - 1)}
        if p.truth is not None:
            entry['truth'] = np.asarray(p.truth, dtype=float)
            steps = truth_collisions(problem, p.truth)
            if steps is not None:
                entry['truth_collision_steps'] = steps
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
        'seed_blocks': int(record.seed_blocks),
        'lqr_state_weight': [float(v) for v in record.lqr_state_weight],
        'lqr_control_weight': [float(v) for v in record.lqr_control_weight],
        'close_threshold': CLOSE_THRESHOLD, 'landmark_disc_radius': LANDMARK_DISC_RADIUS,
        'timing': dict(record.timing), 'notes': list(record.notes),
        'plans': plans, 'table': rows, 'claims': claims, 'figures': dict(FIGURES),
        'filters': list(record.filters), 'promise_factor': PROMISE_FACTOR,
        'promise': promise, 'best_execution': best_execution(promise),
        'lowest_executed': lowest_executed(promise, replanning),
        'executions': execution_rows(record),
        'replanning': replanning,
    }
    if replanning:
        summary['figures'].update(REPLANNING_FIGURE)
    collisions = collision_rows(record)
    if collisions:
        summary['collisions'] = collisions
        summary['figures'].update(COLLISION_FIGURE)
    return clean(summary)
