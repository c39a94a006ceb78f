"""The command line ``og-bench``: planner sweeps on Dask distributed (``docs/SWEEPS.md``).

``og-bench run --output DIR [--scenarios all|library|everything|a,b] [--planners all|a,b]
[--filters ekf,iekf] [--replan none[,deviation]] [--runs 2000] [--seed 0]
[--plan-time-limit 30] [--workers 2 | --scheduler ADDRESS] [--retry-failed]
[--progress | --no-progress]``
    Runs the sweep's tasks (:func:`~og_planner.sweep.tasks.sweep_tasks`) that are not yet in
    ``DIR/results.jsonl`` on a ``LocalCluster`` of ``--workers`` processes or on the cluster
    of ``--scheduler`` (:func:`~og_planner.sweep.runner.run_sweep`), appending a line per
    finished task: run it again with the same ``DIR`` to resume an interrupted sweep. Failed
    tasks are lines with ``status: failed`` (exit code 0: the sweep ran; the summary line
    counts them); ``--retry-failed`` runs them again. Ctrl-C closes the cluster and exits 130
(one line; resumable).
``og-bench report DIR [--readme-table]``
    Writes ``DIR/report.md`` and its figures (:func:`~og_planner.sweep.report.sweep_report`);
    ``--readme-table`` prints the README's table per scenario group
    (:func:`~og_planner.sweep.report.readme_table`).

Bad arguments: one line on stderr, exit code 2; a bad value (unknown scenario, planner or
filter, runs < 1, no results table): one line, exit code 1 before anything runs
(:mod:`og_planner.cli_errors`).
"""
from __future__ import annotations

import sys
from typing import List, Optional, Sequence

from og_planner.cli_errors import OneLineParser, fail
from og_planner.core.models.errors import ProblemError
from og_planner.sweep.tasks import FILTERS, PLAN_TIME_LIMIT, PLANNERS

__all__ = ['main', 'parser']


def _names(text: str, every: Sequence[str]) -> List[str]:
    if text.strip() == 'all':
        return list(every)
    return [s.strip() for s in text.split(',') if s.strip()]


def parser() -> OneLineParser:
    """Return the argument parser of ``og-bench``."""
    p = OneLineParser(prog='og-bench', description='Planner sweeps (scenarios x planners x '
                      'filters x replanning x Monte-Carlo runs) on Dask distributed.')
    sub = p.add_subparsers(dest='command', required=True)
    run = sub.add_parser('run', help='run (or resume) a sweep into DIR/results.jsonl')
    run.add_argument('--output', required=True, metavar='DIR',
                     help='the sweep folder (results.jsonl; an existing one is resumed)')
    run.add_argument('--scenarios', default='all',
                     help='"all" (the bundled scenarios), "library" (the scenario library), '
                     '"everything" (both) or a comma-separated list of those, names, problem files '
                     'or generated problems generated:KIND:SEED (default all)')
    run.add_argument('--planners', default='all',
                     help=f'"all" or some of {",".join(PLANNERS)} (default all)')
    run.add_argument('--filters', default=','.join(FILTERS),
                     help='filters every plan is executed with (default ekf,iekf; lin_aware '
                     'also with slr, the filter of its promise)')
    run.add_argument('--replan', default='none',
                     help='replanning modes: none, deviation, "every step" (default none)')
    run.add_argument('--runs', type=int, default=2000, help='Monte-Carlo runs (default 2000)')
    run.add_argument('--seed', type=int, default=0,
                     help='base seed (default 0); each Monte Carlo seeds from a hash of its '
                     'scenario, runs and this')
    run.add_argument('--plan-time-limit', type=float, default=PLAN_TIME_LIMIT, metavar='S',
                     help=f'time limit of each plan [s] (default {PLAN_TIME_LIMIT:g}; 0: none); '
                     'a plan that reaches it (status time_limit) is executed as it is')
    where = run.add_mutually_exclusive_group()
    where.add_argument('--workers', type=int, default=2,
                       help='worker processes of the LocalCluster (default 2)')
    where.add_argument('--scheduler', metavar='ADDRESS',
                       help='an existing Dask scheduler (tcp://host:8786) instead')
    run.add_argument('--retry-failed', action='store_true',
                     help='run the tasks whose line says failed again')
    run.add_argument('--progress', action='store_true', default=None,
                     help='progress bar on stderr (default: when stderr is a terminal)')
    run.add_argument('--no-progress', dest='progress', action='store_false')
    rep = sub.add_parser('report', help='write DIR/report.md and its figures')
    rep.add_argument('output', metavar='DIR')
    rep.add_argument('--readme-table', action='store_true',
                     help='also print the compact table for the README (per scenario group) '
                     'on stdout instead of the report\'s path')
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``og-bench``; return the exit code."""
    args = parser().parse_args(argv)
    if args.command == 'report':
        from og_planner.sweep.report import sweep_report

        from og_planner.sweep.report import readme_table
        from og_planner.sweep.results import read_results

        try:
            path = sweep_report(args.output)
        except (FileNotFoundError, OSError) as exc:
            return fail('og-bench', exc)
        print(readme_table(list(read_results(args.output).values())) if args.readme_table
              else path)
        return 0
    from og_planner.sweep.runner import run_sweep, sweep_client
    from og_planner.sweep.tasks import load_sweep_problem, scenario_names, sweep_tasks

    from og_planner.core.estimation.filters import check_filter

    try:
        scenarios = scenario_names(args.scenarios)
        filters = _names(args.filters, FILTERS)
        tasks = sweep_tasks(scenarios, _names(args.planners, PLANNERS), filters,
                            _names(args.replan, ()), runs=args.runs, seed=args.seed,
                            time_limit=args.plan_time_limit or None)
        if args.scheduler is None and args.workers < 1:
            raise ProblemError.for_field('workers', args.workers, 'must be an integer >= 1')
        for name in filters:  # a typo fails here, not as a failed line per task
            check_filter(name)
        for name in scenarios:
            load_sweep_problem(name)
    except ProblemError as exc:
        return fail('og-bench', exc)
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    try:
        with sweep_client(args.workers, args.scheduler) as client:
            outcome = run_sweep(client, tasks, args.output, progress=progress,
                                retry_failed=args.retry_failed)
    except (OSError, TimeoutError) as exc:  # the folder taken, the cluster unreachable
        return fail('og-bench', exc)
    except KeyboardInterrupt:  # the finished tasks' lines are written: resumable
        print(f'og-bench: interrupted; the same command resumes from '
              f'{args.output}/results.jsonl', file=sys.stderr)
        return 130
    counts = ', '.join(f'{v} {k}' for k, v in sorted(outcome.statuses.items())) or 'none'
    print(f'og-bench: {len(outcome.ran)} tasks run ({counts}), {len(outcome.skipped)} already '
          f'in {args.output}/results.jsonl, {outcome.elapsed:.1f} s; og-bench report '
          f'{args.output} writes the report')
    return 0


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
