#!/usr/bin/env python3
r"""og-bench on 1 worker vs N workers (issue 18): wall time, speed-up, identical numbers.

What is timed
-------------
For each worker count of ``--workers`` (default ``1,2``), a fresh sweep
(:func:`~og_planner.sweep.tasks.sweep_tasks` of ``--scenarios`` × ``--planners`` × the
filters ekf, iekf (+ slr for lin_aware) × ``--runs`` Monte-Carlo runs, no replanning) into a
new folder, on a new ``LocalCluster`` (:func:`~og_planner.sweep.runner.sweep_client`):
``sweep`` is the wall time of :func:`~og_planner.sweep.runner.run_sweep` (every plan and
Monte Carlo), ``cluster`` the start of the cluster (worker processes importing the core).
The speed-up is ``sweep(fewest workers) / sweep(N)``; the result tables
(:func:`~og_planner.sweep.results.result_table`, wall times left out) of every run are
compared to the first's to 1e-12 (relative) and the check is printed. The machine's load
average is printed with it (other processes on the cores slow the N-worker run most).

Run::

    python bench/bench_sweep.py                       # small: 2 paper scenarios, 200 runs
    python bench/bench_sweep.py --scenarios all --planners all --runs 2000   # docs/SWEEPS.md

Prints one JSON object (the last line) with the numbers.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'og_planner'))

from og_planner.sweep.results import read_results, result_table  # noqa: E402
from og_planner.sweep.runner import run_sweep, sweep_client  # noqa: E402
from og_planner.sweep.tasks import PLANNERS, scenario_names, sweep_tasks  # noqa: E402


def _same(a: dict, b: dict) -> bool:
    if sorted(a) != sorted(b):
        return False
    for key, fields in a.items():
        if sorted(fields) != sorted(b[key]):
            return False
        for name, va in fields.items():
            vb = b[key][name]
            if isinstance(va, float) and isinstance(vb, float):
                if not math.isclose(va, vb, rel_tol=1e-12, abs_tol=1e-300):
                    return False
            elif va != vb:
                return False
    return True


def main() -> int:
    """Run the benchmark; print a table and the JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--scenarios', default='paper_range_squared,paper_range')
    ap.add_argument('--planners', default='all')
    ap.add_argument('--runs', type=int, default=200)
    ap.add_argument('--workers', default='1,2')
    ap.add_argument('--keep', metavar='DIR', help='write the sweeps to DIR/w<N> (kept)')
    args = ap.parse_args()
    planners = list(PLANNERS) if args.planners == 'all' else args.planners.split(',')
    tasks = sweep_tasks(scenario_names(args.scenarios), planners, runs=args.runs)
    counts = [int(w) for w in args.workers.split(',')]
    rows, tables = [], []
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(args.keep) if args.keep else Path(tmp)
        for n in counts:
            out = base / f'w{n}'
            if (out / 'results.jsonl').exists():
                (out / 'results.jsonl').unlink()
            t0 = time.perf_counter()
            with sweep_client(workers=n) as client:
                t1 = time.perf_counter()
                outcome = run_sweep(client, tasks, out, progress=sys.stderr.isatty())
            t2 = time.perf_counter()
            tables.append(result_table(read_results(out).values()))
            rows.append({'workers': n, 'cluster_s': t1 - t0, 'sweep_s': outcome.elapsed,
                         'total_s': t2 - t0, 'statuses': outcome.statuses,
                         'load_average': os.getloadavg()})
            print(f'{n} worker(s): sweep {outcome.elapsed:8.1f} s, cluster start '
                  f'{t1 - t0:5.1f} s, {len(tasks)} tasks {outcome.statuses}, load '
                  f'{os.getloadavg()[0]:.1f}', flush=True)
    ref = min(rows, key=lambda r: r['workers'])
    for r, t in zip(rows, tables):
        r['speedup'] = ref['sweep_s'] / r['sweep_s'] if r['sweep_s'] > 0 else float('nan')
        r['identical_to_first'] = _same(tables[0], t)
        print(f'{r["workers"]} worker(s): speed-up {r["speedup"]:.2f}x over '
              f'{ref["workers"]}, identical numbers to the first run: '
              f'{r["identical_to_first"]}')
    print(json.dumps({'scenarios': args.scenarios, 'planners': planners, 'runs': args.runs,
                      'tasks': len(tasks), 'cpu_count': os.cpu_count(), 'rows': rows}))
    return 0 if all(r['identical_to_first'] for r in rows) else 1


if __name__ == '__main__':
    sys.exit(main())
