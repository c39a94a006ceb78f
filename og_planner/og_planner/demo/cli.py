"""The run command ``og-demo``: plan, execute, record and report, across processes.

It starts the three installed executables — ``planner_node`` and ``tracker_node``
(og_planner) and ``sim_robot_node`` (sim_robot), exactly what ``ros2 run`` starts — and
``recorder_node`` on a leased ``ROS_DOMAIN_ID`` with discovery on localhost, then, as a
ROS client:

1. asks the planner for the initial path's evaluation (objective ``initial``), the OG plan
   (condition number, as in the paper), the T-LQG plan and the linearization-aware plan
   (``lin_aware``, docs/LINEARIZATION_AWARE.md) of the scenario;
2. executes each plan through the tracker's ``execute`` action with the filter the plan
   names (the tracker's ``filter: auto``: ``slr`` for ``lin_aware``, the EKF otherwise; the
   robot is reset with a seed before each execution, so runs are reproducible);
3. prints, per step, the planned tr P⁺_t next to the executed EKF tr P_t, and the sums;
4. publishes the run's settings on ``run_info``, closes the bag, and writes the report
   from the bag alone (:func:`og_planner.report.bag_reader.record_from_bag`: the Monte Carlo is
   re-run from the recorded plans and seeds, ``--runs`` runs per plan and filter, default
   :data:`~og_planner.core.evaluation.monte_carlo.DEFAULT_RUNS`, with a progress bar over
   the plans × filters on a terminal; ``--seed-blocks B`` checks every interval against
   ``B`` further seed blocks, default none: the check multiplies the Monte Carlo, the bulk
   of the demo's time) into ``runs/<timestamp>/<scenario>/``: ``bag/``, ``summary.json``,
   ``report.md`` and the figures.

``--scenario all`` does this for every paper scenario and writes a top-level
``report.md`` with the verdicts on the paper's claims. Ctrl-C (SIGINT) or SIGTERM stops
every process it started, cleanly, by PID; the bag of what happened so far stays readable.

This module is og-demo's orchestration and command line; the graph it runs through (the
processes and the ROS client: :class:`~og_planner.demo.graph.DemoGraph`,
:func:`~og_planner.demo.graph.run_plans`) is :mod:`og_planner.demo.graph`.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from pathlib import Path
from typing import Optional, Sequence

from og_planner.demo.graph import DemoGraph, ExecutedPlan, run_plans, write_params_file


def default_params_file(scenario: str = 'paper_range_squared') -> Optional[Path]:
    """Find the installed ``share/og_planner/config/<scenario>.yaml``, if any.

    The bundled parameter files: ``paper_range_squared`` (the default) and the diff-drive
    robot's ``diff_drive_range`` and ``diff_drive_range_bearing``.
    """
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = Path(prefix) / 'share' / 'og_planner' / 'config' / f'{scenario}.yaml'
        if prefix and candidate.is_file():
            return candidate
    return None


def format_table(results: Sequence[ExecutedPlan]) -> str:
    """Per-step planned vs executed traces of every plan, then the sums."""
    lines = []
    for r in results:
        head = (f'== {r.label}: objective={r.objective}'
                f'{"/" + r.measure if r.measure else ""}  filter={r.executed_filter or r.filter}'
                f'  status={r.solver_status}  '
                f'iterations={r.iterations}  solve={1e3 * r.solve_time:.1f} ms')
        lines.append(head)
        if not r.success:
            lines.append(f'   plan failed: {r.message}')
            continue
        lines.append(f'   {"t":>3}  {"planned tr P+":>14}  {"executed tr P":>14}  {"ratio":>7}')
        for t, planned in enumerate(r.planned_traces):
            executed = r.executed_traces[t] if t < len(r.executed_traces) else float('nan')
            ratio = executed / planned if planned > 0 else float('nan')
            lines.append(f'   {t:>3}  {planned:>14.6f}  {executed:>14.6f}  {ratio:>7.3f}')
        lines.append(f'   {"sum":>3}  {r.planned_sum_trace:>14.6f}  {r.executed_sum_trace:>14.6f}'
                     '   (t = 1..K)')
        if r.replans or r.replan_failures:
            lines.append(f'   replanned {r.replans} times from the live belief (revision '
                         f'{r.revision}; {r.replan_failures} replans failed)')
        if r.verdict_reasons:
            lines.append('   execution verdict: failed (' + '; '.join(r.verdict_reasons) + ')')
        elif not r.executed_success:
            lines.append(f'   execution failed: {r.executed_message}')
        else:
            lines.append('   execution verdict: consistent (NIS windows, gated steps, goal ball)')
    lines.append('')
    lines.append(f'{"plan":>9}  {"planned Σ tr P+":>16}  {"executed Σ tr P":>16}  '
                 f'{"exec/plan":>9}  {"status":>16}')
    for r in results:
        ratio = (r.executed_sum_trace / r.planned_sum_trace
                 if r.success and r.planned_sum_trace > 0 else float('nan'))
        lines.append(f'{r.label:>9}  {r.planned_sum_trace:>16.6f}  {r.executed_sum_trace:>16.6f}'
                     f'  {ratio:>9.3f}  {r.solver_status:>16}')
    return '\n'.join(lines)



def run_info_text(scenario: str, results: Sequence[ExecutedPlan], seed: int, runs: int,
                  mc_seed: int, params: Path) -> str:
    """Build the ``run_info`` JSON of a demo run (:func:`~.run_info.make_run_info`)."""
    from og_planner.report.run_info import make_run_info

    plans = [{'label': r.label, 'objective': r.objective, 'measure': r.measure,
              'status': r.solver_status, 'iterations': r.iterations,
              'solve_time': r.solve_time, 'objective_value': r.objective_value,
              'message': r.message, 'executed': bool(r.success), 'execution_seed': seed,
              'execution_message': r.executed_message, 'filter': r.filter,
              'executed_filter': r.executed_filter, 'plan_id': r.plan_id} for r in results]
    return make_run_info(scenario, plans, execution_seed=seed, monte_carlo_runs=runs,
                         monte_carlo_seed=mc_seed, params_file=str(params))


def scenario_params(scenario: str, out_dir: Path) -> Path:
    """Give the parameter file of a scenario.

    The installed ``config/<scenario>.yaml`` of a bundled scenario that has one
    (:func:`default_params_file`), else one written from
    :func:`og_planner.core.models.scenarios.load_scenario` into ``out_dir``.
    """
    from og_planner.core.models.scenarios import SCENARIOS, load_scenario

    installed = default_params_file(scenario) if scenario in SCENARIOS else None
    if installed is not None:
        return installed
    return write_params_file(load_scenario(scenario), out_dir / 'params.yaml')


def run_scenario(scenario: str, out_dir: Path, params: Path, seed: int, runs: int,
                 mc_seed: int, timeout: float, progress: bool, quiet: bool = False,
                 replan: str = 'none', seed_blocks: int = 0):
    """Plan, execute and record one scenario through the graph, then report from the bag.

    ``replan`` is the tracker's ``replan_mode`` (``none``, ``every``, ``deviation``);
    ``seed_blocks`` the report's seed-block checks
    (:func:`~og_planner.report.bag_reader.record_from_bag`).
    Returns ``(results, summary)``: the executed plans and the report's summary dict.
    """
    from og_planner.report.bag_reader import record_from_bag
    from og_planner.report.writer import write_report

    out_dir.mkdir(parents=True, exist_ok=True)
    bag = out_dir / 'bag'
    with DemoGraph(params, out_dir / 'logs', ['-p', 'tracker:reset_robot_on_execute:=false',
                                              '-p', f'tracker:replan_mode:={replan}'],
                   timeout=timeout, record=bag) as graph:
        results = run_plans(graph.client, seed=seed)
        if not quiet:
            print(f'og-demo: {scenario}: params {params}, ROS_DOMAIN_ID {graph.domain_id}, '
                  f'seed {seed}')
            print(format_table(results))
        dead = graph.dead()
        if dead:
            raise RuntimeError(f'node(s) exited early: {dead}; logs in {out_dir / "logs"}')
        code = graph.finish_recording(run_info_text(scenario, results, seed, runs, mc_seed,
                                                    params))
        if code != 0:
            raise RuntimeError(f'recorder_node exited with {code}; see {out_dir / "logs"}')
    record = record_from_bag(bag, runs=runs, progress=progress, seed_blocks=seed_blocks)
    paths = write_report(record, out_dir)
    summary = json.loads(paths['summary'].read_text(encoding='utf-8'))
    return results, summary


def format_verdicts(summary: dict) -> str:
    """One line per claim of the paper: confirmed or not, with the numbers.

    A scenario that is not the paper's has none: one line saying so.
    """
    from og_planner.report.markdown import no_claim_text

    lines = []
    for claim in summary.get('claims', []):
        lines.append(f'  [{claim["verdict"]}] {claim["statement"]}: {claim["detail"]}')
    return '\n'.join(lines) or '  ' + no_claim_text(summary.get('scenario') or 'this problem')


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``og-demo``."""
    from og_planner.core.evaluation.monte_carlo import DEFAULT_RUNS
    from og_planner.core.execution.replan_policy import DEPRECATED_REPLAN_MODES, REPLAN_MODES
    from og_planner.core.models.scenarios import PAPER_SCENARIOS, SCENARIOS
    from og_planner.report.cli import int_at_least

    parser = argparse.ArgumentParser(prog='og-demo', description=__doc__.split('\n')[0])
    parser.add_argument('--scenario', default='paper_range_squared',
                        choices=[*SCENARIOS, 'all'],
                        help='bundled scenario, or "all" (the paper\'s three; default: '
                             'paper_range_squared, the paper\'s first: the README\'s main job)')
    parser.add_argument('--params-file', type=Path, default=None,
                        help='ROS parameter YAML for all nodes instead of the scenario\'s')
    parser.add_argument('--seed', type=int_at_least(0), default=0,
                        help='reset seed of the robot before each execution (default 0)')
    parser.add_argument('--runs', type=int_at_least(1), default=DEFAULT_RUNS,
                        help=f'Monte-Carlo runs per plan and filter in the report (default '
                             f'{DEFAULT_RUNS})')
    parser.add_argument('--seed-blocks', type=int_at_least(0), default=0, metavar='B',
                        help='check every Monte-Carlo interval of the report against B '
                             'further independent seed blocks and mark heavy-tailed cells '
                             '(default 0: no check; it multiplies the Monte Carlo time)')
    parser.add_argument('--mc-seed', type=int_at_least(0), default=0,
                        help='Monte-Carlo seed: run i is reset with mc_seed + i (default 0)')
    parser.add_argument('--out', type=Path, default=Path('runs'),
                        help='parent of the runs/<timestamp>/ folder (default: runs)')
    parser.add_argument('--timeout', type=float, default=30.0,
                        help='bound on every wait [s] (default 30)')
    parser.add_argument('--replan', default='none',
                        choices=[*REPLAN_MODES, *DEPRECATED_REPLAN_MODES],
                        help='the tracker\'s replan_mode: replan from the live belief every '
                             'replan_period steps or on deviation (default none; off: the '
                             'deprecated spelling of none)')
    parser.add_argument('--progress', action=argparse.BooleanOptionalAction, default=None,
                        help='progress bar over the report\'s plans × filters, the Monte '
                             'Carlo\'s below it (default: when stderr is a terminal)')
    args = parser.parse_args(argv)
    if args.params_file is not None and not args.params_file.is_file():
        parser.error(f'--params-file: no such file: {args.params_file}')
    if args.params_file is not None and args.scenario == 'all':
        parser.error('--params-file cannot be combined with --scenario all')
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    if args.replan in DEPRECATED_REPLAN_MODES:
        new = DEPRECATED_REPLAN_MODES[args.replan]
        print(f'og-demo: --replan {args.replan} is deprecated, use --replan {new}',
              file=sys.stderr)
        args.replan = new

    from og_planner.bag.errors import BagError
    from og_planner.core.models.errors import ProblemError
    from og_planner.ros.processes import ExecutableNotFoundError
    from og_planner.report.records import ReportError
    from og_planner.report.writer import timestamp_dir
    from og_planner.report.experiments import write_overview
    from og_planner.report.markdown import heavy_tail_flag

    # SIGINT (also when inherited as ignored) and SIGTERM: unwind, stop the nodes (the
    # recorder first, so that its bag is closed), exit.
    def _terminate(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGINT, _terminate)
    signal.signal(signal.SIGTERM, _terminate)

    root = timestamp_dir(args.out)
    scenarios = list(PAPER_SCENARIOS) if args.scenario == 'all' else [args.scenario]
    overview = []
    ok = True
    try:
        for scenario in scenarios:
            out_dir = root / scenario
            out_dir.mkdir(parents=True, exist_ok=True)
            params = args.params_file or scenario_params(scenario, out_dir)
            results, summary = run_scenario(scenario, out_dir, params, args.seed, args.runs,
                                            args.mc_seed, args.timeout, progress,
                                            replan=args.replan, seed_blocks=args.seed_blocks)
            ok = ok and all(r.graph_ok for r in results)
            overview.append((scenario, summary))
            claims = ' and the paper\'s claims' if summary.get('claims') else ''
            print(f'\nMonte Carlo ({args.runs} runs per plan, seed {args.mc_seed}){claims} for '
                  f'{scenario}:')
            for row in summary.get('table', []):
                print(f'  {row["title"]:>24}: planned Σ tr P+ {row["sum_planned_trace"]:.4g}, '
                      f'MC Σ tr MSE {row["mc_sum_mse_trace"]:.4g}, '
                      f'MC/planned {row["ratio"]:.3g}'
                      f'{heavy_tail_flag(row.get("mc_seed_blocks"))}')
            print(format_verdicts(summary))
            print(f'report: {out_dir / "report.md"}')
        if len(scenarios) > 1:
            intro = (f'Through the ROS graph (og-demo): for each scenario the planner node\'s '
                     f'initial-path evaluation, OG plan (condition number), T-LQG plan and '
                     f'linearization-aware plan (lin_aware), one execution per plan through '
                     f'the tracker (with the filter the plan names: SLR for lin_aware, the '
                     f'EKF otherwise) and the simulated robot (reset seed {args.seed}), '
                     f'recorded as a rosbag2 bag, and {args.runs} Monte-Carlo closed-loop runs '
                     f'per plan (seed {args.mc_seed}) re-computed from the bag with the '
                     f'tracker\'s filters and LQG feedback.')
            top = write_overview(root, overview, args.runs, args.mc_seed, args.seed, intro)
            print(f'\nall scenarios: {top}')
        return 0 if ok else 1
    except KeyboardInterrupt:
        bags = sorted(str(b) for b in root.glob('*/bag') if b.is_dir())
        print('og-demo: interrupted; nodes stopped; ' + (
            f'what was recorded is in {", ".join(bags)}' if bags else
            'nothing was recorded (the recorder had not started)'), file=sys.stderr)
        return 130
    except (TimeoutError, RuntimeError, ExecutableNotFoundError, BagError, ReportError,
            ProblemError, OSError) as err:
        print(f'og-demo: {err}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
