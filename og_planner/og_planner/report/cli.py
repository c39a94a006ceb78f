"""The command lines ``og-report`` (:func:`main`) and ``og-report-all`` (:func:`main_all`).

``og-report <bag> [-o OUT] [--runs N] [--seed-blocks B] [--repair-in-place]``
    Rebuilds the report from a recorded bag alone (read with
    :func:`og_planner.bag.contents.read_bag`, then
    :func:`~og_planner.report.bag_reader.record_from_contents`); the bag is only read: an
    unfinished one (a killed recorder) is reported from a repaired temporary copy, and
    said so, unless ``--repair-in-place`` repairs the bag itself first (as
    ``og-bag-repair``). A missing, empty, foreign or unrecoverable bag (or one without
    plans) ends with exit code 1 and one line on stderr saying which. The planning core is
    imported only after the bag was read (and for ``--help``, which names the Monte Carlo's
    default runs), so a file that is no bag is refused at once.
``og-report-all [-o ROOT] [--runs N] [--seed-blocks B] ...``
    The offline reports of every paper scenario
    (:func:`~og_planner.report.experiments.report_all`).

``--seed-blocks B`` checks every Monte-Carlo interval against ``B`` further independent
seed blocks of the same runs (:mod:`og_planner.core.evaluation.seed_blocks`; a heavy-tailed
cell is marked in the tables). Default 4 for ``og-report-all``: its tables are the
project's results, and the check costs ``B`` times the Monte Carlo without replanning
(the replanning Monte Carlo, the longest part, is not checked). Default 0 for
``og-report``: it is the last stage of ``og-demo`` (the main job, whose time target
counts every Monte Carlo) and rebuilds one recorded run; ask for the check with the
option. ``--progress`` (default: when stderr is a terminal) shows a bar over the plans ×
filters and the Monte Carlo's below it.

Bad arguments are one line on stderr and exit code 2
(:class:`og_planner.cli_errors.OneLineParser`).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional, Sequence

from og_planner.bag.contents import read_bag
from og_planner.bag.errors import BagError
from og_planner.cli_errors import OneLineParser, fail

__all__ = ['int_at_least', 'main', 'main_all']


def int_at_least(minimum: int):
    """Return an argparse ``type``: an integer ``>= minimum`` (a one-line error otherwise)."""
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


def _help_filled_in_by(fill):
    """Return an argparse ``-h/--help`` action that calls ``fill()`` before the help.

    For help texts that need an import the command defers (``og-report`` imports the
    planning core only after the bag was read).
    """
    class Help(argparse.Action):
        def __init__(self, option_strings, dest, **kwargs):
            super().__init__(option_strings, dest=argparse.SUPPRESS,
                             default=argparse.SUPPRESS, nargs=0,
                             help='show this help message and exit')

        def __call__(self, parser, namespace, values, option_string=None):
            fill()
            parser.print_help()
            parser.exit()

    return Help


def _runs_help(default_runs: int) -> str:
    return (f'Monte-Carlo runs per plan and filter (default: the recorded run_info\'s, else '
            f'{default_runs})')


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``og-report <bag> [-o OUT] [--runs N] [--seed-blocks B] [--repair-in-place]``.

    The report of a recorded run.

    Returns
    -------
    int
        0 on success; 1 when the bag is missing, empty, unfinished, truncated, corrupt,
        foreign or holds no plan (one line on stderr saying which); 2 for bad arguments.
    """
    parser = OneLineParser(prog='og-report', description='Rebuild summary.json, report.md and '
                            'the figures of an og-demo run from its bag (re-running the Monte '
                            'Carlo with the recorded seeds).', add_help=False)

    def fill_runs_help():
        from og_planner.core.evaluation.monte_carlo import DEFAULT_RUNS
        runs_action.help = _runs_help(DEFAULT_RUNS)

    parser.add_argument('-h', '--help', action=_help_filled_in_by(fill_runs_help))
    parser.add_argument('bag', type=Path, help='the bag directory (ros2 bag / recorder_node)')
    parser.add_argument('-o', '--output', type=Path, default=None,
                        help='output folder (default: <bag>_report next to the bag)')
    runs_action = parser.add_argument('--runs', type=_positive_int, default=None,
                                      help=_runs_help('the Monte Carlo\'s'))
    parser.add_argument('--seed-blocks', type=_seed, default=0, metavar='B',
                        help='check every Monte-Carlo interval against B further independent '
                             'seed blocks of the same runs, and mark heavy-tailed cells '
                             '(default 0: no check; og-report-all checks 4)')
    parser.add_argument('--progress', action=argparse.BooleanOptionalAction, default=None,
                        help='progress bars on stderr, one over the plans × filters '
                             '(default: when stderr is a terminal)')
    parser.add_argument('--repair-in-place', action='store_true',
                        help='an unfinished bag (recorder killed) is repaired in place first, '
                             'as og-bag-repair does (the original moved to <bag>.unfinished); '
                             'default: the report reads a repaired temporary copy and the bag '
                             'is left as it is')
    args = parser.parse_args(argv)
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    try:
        contents = read_bag(args.bag, 'in_place' if args.repair_in_place else 'copy')
    except Exception as exc:  # never a traceback for a bad input
        return fail('og-report', exc, (BagError, OSError), f'cannot read {args.bag}')
    # Imported only now (about 2 s: scipy through the core): a file that is no bag was
    # refused above without them.
    from og_planner.core.models.errors import ProblemError
    from og_planner.report.bag_reader import record_from_contents
    from og_planner.report.records import ReportError
    from og_planner.report.writer import write_report

    try:
        record = record_from_contents(contents, runs=args.runs, progress=progress,
                                      seed_blocks=args.seed_blocks)
        for note in record.notes:
            if note.startswith('unfinished bag'):
                print(f'og-report: {note}', file=sys.stderr)
        out = args.output or args.bag.parent / f'{args.bag.name}_report'
        paths = write_report(record, out)
    except Exception as exc:  # never a traceback for a bad input
        return fail('og-report', exc, (BagError, ReportError, ProblemError, OSError),
                    f'cannot read {args.bag}')
    print(paths['report'])
    return 0


def main_all(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``og-report-all``: every scenario offline, reports and the overview.

    ``og-report-all [-o ROOT] [--runs N] [--seed S] [--seed-blocks B] [--scenario NAME ...]
    [--replan MODE ...] [--filters F,F] [--replan-filters F,F]``.

    Returns
    -------
    int
        0 when every report was written (a claim that is not confirmed is a finding, not
        an error); 1 on failure (one line on stderr); 2 for bad arguments.
    """
    from og_planner.core.evaluation.monte_carlo import DEFAULT_RUNS
    from og_planner.core.evaluation.seed_blocks import DEFAULT_SEED_BLOCKS
    from og_planner.core.models.errors import ProblemError
    from og_planner.core.models.scenarios import PAPER_SCENARIOS, SCENARIOS
    from og_planner.report.experiments import DEFAULT_REPLAN_MODES, report_all
    from og_planner.core.estimation.filters import FILTERS
    from og_planner.report.records import EXECUTION_FILTERS, REPLAN_POLICIES, ReportError

    parser = OneLineParser(prog='og-report-all', description='Offline (no ROS): plan '
                            'initial / OG / T-LQG on every paper scenario, Monte-Carlo them '
                            'and write runs/<timestamp>/<scenario>/ reports plus a top-level '
                            'report.md with the verdicts on the paper\'s claims.')
    parser.add_argument('-o', '--output', type=Path, default=Path('runs'),
                        help='parent folder of the <timestamp> folder (default: runs)')
    parser.add_argument('--runs', type=_positive_int, default=DEFAULT_RUNS,
                        help=f'Monte-Carlo runs per plan and filter (default {DEFAULT_RUNS})')
    parser.add_argument('--seed', type=_seed, default=0,
                        help='Monte-Carlo seed: run i is reset with seed + i (default 0)')
    parser.add_argument('--seed-blocks', type=_seed, default=DEFAULT_SEED_BLOCKS, metavar='B',
                        help='check every Monte-Carlo interval without replanning against B '
                             'further independent blocks of the same runs (block b from seed '
                             '+ runs b) and mark heavy-tailed cells; 0: no check (default '
                             f'{DEFAULT_SEED_BLOCKS})')
    parser.add_argument('--execution-seed', type=_seed, default=0,
                        help='reset seed of the one replayed execution per plan (og-demo '
                             '--seed; default 0)')
    parser.add_argument('--scenario', nargs='+', default=None, metavar='NAME',
                        help=f'scenarios of {", ".join(SCENARIOS)} or problem files '
                             f'(default: the paper\'s {", ".join(PAPER_SCENARIOS)})')
    parser.add_argument('--progress', action=argparse.BooleanOptionalAction, default=None,
                        help='progress bars on stderr, one over the plans × filters of each '
                             'scenario (default: when stderr is a terminal)')
    parser.add_argument('--replan', nargs='+', default=list(DEFAULT_REPLAN_MODES),
                        choices=[*REPLAN_POLICIES, 'none'], metavar='MODE',
                        help='every plan is also executed replanning in these modes '
                             f'({", ".join(REPLAN_POLICIES)}; none: no replanning; default '
                             f'{" ".join(DEFAULT_REPLAN_MODES)})')
    parser.add_argument('--filters', default=','.join(EXECUTION_FILTERS), metavar='F,F',
                        help='comma-separated filters every plan is executed with, of '
                             f'{", ".join(FILTERS)} (each plan also with its own; default '
                             f'{",".join(EXECUTION_FILTERS)})')
    parser.add_argument('--replan-filters', default=None, metavar='F,F',
                        help='comma-separated filters of --filters every plan is also '
                             'executed with replanning (each plan also with its own; default: '
                             'every one of --filters). Each replanning Monte Carlo costs a '
                             'solve per replan: fewer filters, a cheaper report')
    args = parser.parse_args(argv)
    filters = tuple(f.strip() for f in args.filters.split(',') if f.strip())
    bad = [f for f in filters if f not in FILTERS]
    if bad or not filters:
        parser.error(f'--filters: unknown filter(s) {bad}; expected some of {", ".join(FILTERS)}')
    replan_filters = None
    if args.replan_filters is not None:
        replan_filters = tuple(f.strip() for f in args.replan_filters.split(',') if f.strip())
        bad = [f for f in replan_filters if f not in filters]
        if bad or not replan_filters:
            parser.error(f'--replan-filters: {bad or "none"} not of --filters '
                         f'{",".join(filters)}')
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    modes = tuple(m for m in args.replan if m != 'none')
    try:
        root = report_all(args.output, runs=args.runs, seed=args.seed,
                          execution_seed=args.execution_seed, scenarios=args.scenario,
                          progress=progress, seed_blocks=args.seed_blocks, replan_modes=modes,
                          filters=filters, replan_filters=replan_filters)
    except (ProblemError, ReportError, OSError) as exc:
        return fail('og-report-all', exc)
    print(root / 'report.md')
    return 0


if __name__ == '__main__':
    sys.exit(main())
