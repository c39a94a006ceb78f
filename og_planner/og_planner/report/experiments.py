"""The offline experiments (planning core only, no ROS graph) behind ``og-report-all``.

:func:`offline_record` plans initial / OG / T-LQG / lin_aware (/ mirror_aware) of a scenario
with :mod:`og_planner.core.planning.optimizer`, replays one execution per plan (the seed of
``og-demo``) and runs the Monte Carlo of every plan with every filter (the EKF, the IEKF, ...
and the plan's own), without and with replanning; :func:`report_all` does so for every paper
scenario and writes ``ROOT/<timestamp>/<scenario>/`` reports plus the overview
:func:`write_overview` (``ROOT/<timestamp>/report.md`` with the claim verdicts, the lowest
executed plan × filter × replanning mode of each scenario, the compact table
:data:`README_TABLE` and :func:`measure_sweep`: the planned ``Σ tr P⁺`` of every Gramian
measure).
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.evaluation.monte_carlo import DEFAULT_RUNS, simulate_run
from og_planner.core.evaluation.seed_blocks import DEFAULT_SEED_BLOCKS
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.problem import PlanningProblem
from og_planner.report.claims import CLOSE_THRESHOLD
from og_planner.report.markdown import readme_table, sweep_markdown, top_level_markdown
from og_planner.report.records import (
    CONDITIONAL_PLANS,
    EXECUTION_FILTERS,
    FILTER_TITLES,
    PLAN_ORDER,
    PlanRecord,
    RunRecord,
    cell_bar,
    run_monte_carlo,
    run_replanning_monte_carlo,
)
from og_planner.report.summary import SUMMARY_FORMAT, SUMMARY_VERSION, clean
from og_planner.report.writer import timestamp_dir, write_report

__all__ = ['DEFAULT_REPLAN_MODES', 'README_TABLE', 'measure_sweep', 'offline_intro',
           'offline_record', 'plan_record', 'refused_plan', 'report_all', 'write_overview']

#: The replanning modes of the offline reports (each plan also executed with them).
DEFAULT_REPLAN_MODES: Tuple[str, ...] = ('deviation',)

#: The compact table of every plan × filter without and with replanning, for the README
#: (:func:`~og_planner.report.markdown.readme_table`), next to the top-level ``report.md``.
README_TABLE = 'readme_table.md'

def offline_record(scenario: str, runs: int = DEFAULT_RUNS, seed: int = 0,
                   execution_seed: Optional[int] = 0, progress: bool = False,
                   max_iterations: int = 200,
                   replan_modes: Sequence[str] = DEFAULT_REPLAN_MODES,
                   seed_blocks: int = 0,
                   filters: Sequence[str] = EXECUTION_FILTERS,
                   replan_filters: Optional[Sequence[str]] = None) -> RunRecord:
    """Plan, execute (offline replay) and Monte-Carlo the plans of a scenario.

    The plans are :data:`~og_planner.report.records.PLAN_ORDER`: the paper's three,
    ``lin_aware`` (its planned covariances are its promise, ``PlanResult.planned_P``) and,
    where a mirror exists (:data:`~og_planner.report.records.CONDITIONAL_PLANS`),
    ``mirror_aware``.

    Parameters
    ----------
    scenario : str
        A bundled scenario name or a problem file
        (:func:`~og_planner.core.models.scenarios.load_scenario`).
    runs : int, optional
        Monte-Carlo runs per plan and filter (default
        :data:`~og_planner.core.evaluation.monte_carlo.DEFAULT_RUNS`).
    seed : int, optional
        Monte-Carlo seed (run ``i``: ``seed + i``).
    execution_seed : int or None, optional
        Seed of the one replayed execution per plan — what ``og-demo --seed`` gives through
        the ROS graph (default 0), with the filter the plan assumes (the tracker's
        ``filter`` "auto"); ``None``: no execution.
    progress : bool, optional
        tqdm progress bars on stderr: one over the plans × filters (and replanning) cells
        (:func:`~og_planner.report.records.cell_bar`), the Monte Carlo's below it.
    max_iterations : int, optional
        Solver iteration limit.
    replan_modes : sequence of str, optional
        Every plan is also executed (same runs and seeds, with each filter of ``filters``
        and its own) replanning in these modes (keys of
        :data:`~og_planner.report.records.REPLAN_POLICIES`; default
        :data:`DEFAULT_REPLAN_MODES`); ``()``: no replanning.
    seed_blocks : int, optional
        Each Monte Carlo without replanning is checked against this many further
        independent seed blocks (:attr:`RunRecord.seed_blocks`; default 0: none).
    filters : sequence of str, optional
        The filters every plan is executed with (:attr:`RunRecord.filters`; default
        :data:`~og_planner.report.records.EXECUTION_FILTERS`; each plan also with its own).
    replan_filters : sequence of str or None, optional
        The filters of ``filters`` every plan is also executed with replanning (each plan
        also with its own; :attr:`RunRecord.replan_filters`); default None: every one.

    Returns
    -------
    RunRecord
    """
    from og_planner.core.models.scenarios import load_scenario

    problem = load_scenario(scenario).validate()
    name = problem.name or str(scenario)
    record = RunRecord(scenario=name, problem=problem, plans=[],
                       seeds={'execution': execution_seed, 'monte_carlo': int(seed)},
                       monte_carlo_runs=int(runs), source='offline (og-report-all: core '
                       'optimizer, RobotSimulator + BeliefEKF + LQGTracker; no ROS graph)',
                       replan_modes=tuple(replan_modes), seed_blocks=int(seed_blocks),
                       filters=tuple(filters),
                       replan_filters=(None if replan_filters is None
                                       else tuple(replan_filters)))
    t0 = time.perf_counter()
    for label, objective, measure in PLAN_ORDER:
        if label in CONDITIONAL_PLANS and not CONDITIONAL_PLANS[label](problem):
            continue
        record.plans.append(plan_record(problem, label, objective, measure, max_iterations))
    record.timing['planning'] = time.perf_counter() - t0
    if execution_seed is not None:
        for p in record.plans:
            if not np.all(np.isfinite(p.covariances)):
                continue
            run = simulate_run(problem, p.states, p.controls, p.covariances,
                               ExecutionSettings(lqr_state_weight=record.lqr_state_weight,
                                                 lqr_control_weight=record.lqr_control_weight,
                                                 filter=p.filter), seed=int(execution_seed))
            p.executed_filter = p.filter
            p.executed_means, p.executed_covariances = run.estimates, run.covariances
            p.truth, p.execution_seed = run.true_states, int(execution_seed)
            p.executed_source = 'offline replay'
            p.executed_message = ('the ROS execution after reset_robot(seed='
                                  f'{execution_seed}) gives the same numbers')
    with cell_bar(record, progress) as bar:
        run_monte_carlo(record, progress, bar)
        run_replanning_monte_carlo(record, progress, bar)
    return record


def plan_record(problem: PlanningProblem, label: str, objective: str, measure: str = '',
                max_iterations: int = 200) -> PlanRecord:
    """Make one plan of a report: ``initial`` evaluated, any other objective planned.

    ``initial`` is the problem's initial guess evaluated
    (:func:`~og_planner.core.planning.plan_result.evaluate`); the others are solved by
    :func:`~og_planner.core.planning.optimizer.plan` with ``PlanSettings(objective, measure,
    max_iterations=max_iterations)``. An objective the core refuses for the problem's models
    (:class:`~og_planner.core.models.errors.ProblemError`) gives :func:`refused_plan`; a plan
    without planned covariances gets NaN ones (neither replayed nor Monte-Carlo'd).
    """
    from og_planner.core.planning.plan_result import evaluate
    from og_planner.core.planning.optimizer import PlanSettings, plan

    try:
        if objective == 'initial':
            res = evaluate(problem, problem.initial_guess())
        else:
            res = plan(problem, PlanSettings(objective, measure or None,
                                             max_iterations=max_iterations))
    except ProblemError as exc:  # an objective the core has not for this problem's models
        return refused_plan(problem, label, objective, measure, str(exc))
    covs = (res.planned_P if res.planned_P is not None else
            np.full((problem.horizon + 1, len(problem.start_mean),
                     len(problem.start_mean)), np.nan))
    return PlanRecord(
        label=label, objective=objective, measure=res.measure or '', status=res.status,
        iterations=int(res.iterations), solve_time=float(res.solve_time),
        states=np.asarray(res.states), controls=np.asarray(res.controls),
        covariances=np.asarray(covs), objective_value=float(res.objective_value),
        message=str(res.message), filter=res.filter)


def refused_plan(problem: PlanningProblem, label: str, objective: str, measure: str,
                 message: str) -> PlanRecord:
    """Build the record of a plan the core refused to make (status ``refused``, no numbers).

    Its states, controls and covariances are NaN, so that it is neither replayed nor
    Monte-Carlo'd (:func:`~og_planner.report.records.run_monte_carlo` notes why) and the
    report lists it with the core's ``message`` (e.g. an objective not implemented for
    the problem's motion model).
    """
    motion = problem.motion()
    horizon = int(problem.horizon)
    return PlanRecord(
        label=label, objective=objective, measure=measure or '', status='refused',
        iterations=0, solve_time=0.0, states=np.full((horizon + 1, motion.n_x), np.nan),
        controls=np.full((horizon, motion.n_u), np.nan),
        covariances=np.full((horizon + 1, motion.n_x, motion.n_x), np.nan),
        objective_value=float('nan'), message=message,
        filter='slr' if objective in ('lin_aware', 'mirror_aware') else 'ekf')


def offline_intro(runs: int, seed: int, execution_seed: Optional[int],
                  seed_blocks: int = 0, filters: Sequence[str] = EXECUTION_FILTERS,
                  replan_modes: Sequence[str] = DEFAULT_REPLAN_MODES,
                  replan_filters: Optional[Sequence[str]] = None) -> str:
    """How :func:`report_all` made its numbers (the top-level report's first paragraph).

    ``filters``, ``replan_modes`` and ``replan_filters`` as given to :func:`offline_record`.
    """
    blocks = (f' Every interval without replanning is checked against {seed_blocks} further '
              f'independent blocks of {runs} runs (seeds {seed} + {runs} b, b = 1..'
              f'{seed_blocks}); ⚠ heavy-tailed marks one that is not honest.'
              if seed_blocks else '')
    names = ', '.join(FILTER_TITLES.get(f, f) for f in dict.fromkeys(filters))
    replanning = (f', each without replanning and replanning ({", ".join(replan_modes)})'
                  if replan_modes else ' (no replanning)')
    if replan_modes and replan_filters is not None:
        replanning += (' — replanning only with the '
                       + ', '.join(FILTER_TITLES.get(f, f) for f in replan_filters)
                       + ' and each plan\'s own filter')
    return (f'Offline with the planning core only (no ROS graph): for each scenario the '
            f'initial path (evaluated), the OG plan (condition number), the T-LQG plan, '
            f'the linearization-aware plan (lin_aware, whose promise assumes the SLR '
            f'filter) and, where range beacons on a line leave a mirror hypothesis, the '
            f'mirror-aware plan (its promise lin_aware\'s; og_planner.core.planning.optimizer), '
            f'one replayed execution per plan (reset '
            f'seed {execution_seed}, what `og-demo --seed {execution_seed}` executes, with '
            f'the filter the plan assumes), and {runs} Monte-Carlo closed-loop runs per '
            f'plan, filter and replanning mode (seed {seed}: run i is reset with {seed} + i, '
            f'common random numbers) with the tracker\'s LQG feedback and each filter of '
            f'{names} (each plan also with the filter its promise assumes){replanning}.'
            + blocks)


def measure_sweep(problem: PlanningProblem) -> List[Dict[str, Any]]:
    """Plan ``problem`` with every Gramian measure, for the OG and the SFIM.

    Reports the planned Σ tr P⁺ of each next to the initial path and T-LQG (the paper's
    figures show the condition number only; its companion report the others).
    """
    from og_planner.core.planning.gramian import MEASURES
    from og_planner.core.planning.plan_result import evaluate
    from og_planner.core.planning.optimizer import PlanSettings, plan

    rows = [{'objective': 'initial', 'measure': '',
             'sum_trace': evaluate(problem, problem.initial_controls).sum_trace,
             'status': 'evaluated'}]
    tlqg = plan(problem, PlanSettings('tlqg'))
    rows.append({'objective': 'tlqg', 'measure': '', 'sum_trace': tlqg.sum_trace,
                 'status': tlqg.status})
    for objective in ('og', 'sfim'):
        for measure in MEASURES:
            r = plan(problem, PlanSettings(objective, measure))
            rows.append({'objective': objective, 'measure': measure,
                         'sum_trace': r.sum_trace, 'status': r.status})
    return rows


def write_overview(root: Path, results: Sequence[Tuple[str, Dict[str, Any]]], runs: int,
                   seed: int, execution_seed: Optional[int], intro: str) -> Path:
    """Write ``root/report.md`` (claim verdicts of every scenario), ``root/summary.json``.

    Per scenario ``summary.json`` holds its claims, table, timing, ``promise`` (every plan ×
    filter without replanning), ``replanning`` (every plan × filter × replanning mode),
    ``best_execution`` and ``lowest_executed`` (:mod:`og_planner.report.summary`), and for a
    problem with obstacles its ``collisions``
    (:func:`~og_planner.report.summary.collision_rows`). ``root/readme_table.md``
    (:data:`README_TABLE`) is made from that ``summary.json`` data
    (:func:`~og_planner.report.markdown.readme_table`).

    ``results`` holds ``(scenario, summary)`` pairs, each summary as written by
    :func:`write_report` into ``root/<scenario>/``; ``intro`` says how the runs were made.
    """
    from og_planner.core.models.scenarios import PAPER_SCENARIOS, load_scenario

    sweeps = [(name, measure_sweep(load_scenario(name))) for name, _ in results
              if name in PAPER_SCENARIOS]
    (root / 'report.md').write_text(
        top_level_markdown(results, runs, intro) + '\n'.join(sweep_markdown(sweeps)) + '\n',
        encoding='utf-8')
    top = {'format': SUMMARY_FORMAT + '/all', 'version': SUMMARY_VERSION,
           'runs': runs, 'seed': seed, 'execution_seed': execution_seed,
           'close_threshold': CLOSE_THRESHOLD,
           'seed_blocks': max((int(s.get('seed_blocks') or 0) for _, s in results), default=0),
           'scenarios': {name: {'claims': s['claims'], 'table': s['table'],
                                'timing': s['timing'], 'promise': s.get('promise') or [],
                                'replanning': s.get('replanning') or [],
                                'best_execution': s.get('best_execution'),
                                'lowest_executed': s.get('lowest_executed'),
                                **({'collisions': s['collisions']} if s.get('collisions')
                                   else {})} for name, s in results},
           'measure_sweep': dict(sweeps)}
    top = clean(top)
    (root / 'summary.json').write_text(json.dumps(top, indent=1, allow_nan=False) + '\n',
                                       encoding='utf-8')
    (root / README_TABLE).write_text('\n'.join(readme_table(top['scenarios'])) + '\n',
                                     encoding='utf-8')
    return root / 'report.md'


def report_all(out_root: os.PathLike = 'runs', runs: int = DEFAULT_RUNS, seed: int = 0,
               execution_seed: Optional[int] = 0, scenarios: Optional[Iterable[str]] = None,
               progress: bool = False, seed_blocks: int = DEFAULT_SEED_BLOCKS,
               replan_modes: Sequence[str] = DEFAULT_REPLAN_MODES,
               filters: Sequence[str] = EXECUTION_FILTERS,
               replan_filters: Optional[Sequence[str]] = None) -> Path:
    """Offline reports of every paper scenario plus a top-level ``report.md``.

    Parameters
    ----------
    out_root : path-like, optional
        Parent folder; the run goes to ``out_root/<timestamp>/`` (default ``runs``).
    runs, seed, execution_seed, progress
        See :func:`offline_record`.
    seed_blocks : int, optional
        Further independent seed blocks per Monte Carlo (:func:`offline_record`; default
        :data:`~og_planner.core.evaluation.seed_blocks.DEFAULT_SEED_BLOCKS`: the tables'
        intervals are checked).
    scenarios : iterable of str, optional
        Default: :data:`og_planner.core.models.scenarios.PAPER_SCENARIOS`.
    replan_modes : sequence of str, optional
        The replanning executions of every plan (:func:`offline_record`; ``()``: none).
    filters : sequence of str, optional
        The filters every plan is executed with (:func:`offline_record`).
    replan_filters : sequence of str or None, optional
        The filters every plan is executed with replanning (:func:`offline_record`; default
        None: every one of ``filters``).

    Returns
    -------
    Path
        The ``out_root/<timestamp>`` folder (``report.md``, ``summary.json``,
        :data:`README_TABLE`, one folder per scenario).
    """
    from og_planner.core.models.scenarios import PAPER_SCENARIOS

    names = list(scenarios) if scenarios is not None else list(PAPER_SCENARIOS)
    root = timestamp_dir(Path(out_root))
    root.mkdir(parents=True)
    results = []
    for name in names:
        record = offline_record(name, runs=runs, seed=seed, execution_seed=execution_seed,
                                progress=progress, seed_blocks=seed_blocks,
                                replan_modes=replan_modes, filters=filters,
                                replan_filters=replan_filters)
        paths = write_report(record, root / record.scenario)
        results.append((record.scenario,
                        json.loads(paths['summary'].read_text(encoding='utf-8'))))
    write_overview(root, results, runs, seed, execution_seed,
                   offline_intro(runs, seed, execution_seed, seed_blocks, filters,
                                 replan_modes, replan_filters))
    return root
