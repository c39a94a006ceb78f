"""Run a sweep's tasks on Dask distributed, writing each result as it comes (resumable).

:func:`sweep_client` gives a :class:`distributed.Client`: on a ``LocalCluster`` of this
machine (``workers`` processes of one thread each, BLAS limited to one thread in each:
``OMP_NUM_THREADS`` / ``OPENBLAS_NUM_THREADS`` / ``MKL_NUM_THREADS`` set before the worker
starts, Dask's ``distributed.nanny.pre-spawn-environ``) or on an existing scheduler
(``scheduler`` address; its workers are started as ``docs/SWEEPS.md`` says).

:func:`run_sweep` submits the plan task of every (scenario, planner) still needed, then its
Monte-Carlo tasks with the plan's future as their argument (Dask runs them once the plan is
made, wherever it is; the dearest first, :func:`plan_priority`, :func:`mc_priority`), and
appends each finished task's line to ``results.jsonl``
(:class:`~og_planner.sweep.results.ResultsWriter`) in the order they finish
(``distributed.as_completed``), with a tqdm bar on stderr. Keys already in the table are not
run again (resume; ``retry_failed`` re-runs the failed ones); a plan already in the table is
read from it, not re-made. The numbers do not depend on the workers (the tasks are pure:
:mod:`og_planner.sweep.tasks`), only the order of the lines does.
"""
from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Dict, Iterator, List, Optional, Sequence

from og_planner.sweep.results import ResultsWriter, read_results
from og_planner.sweep.tasks import (
    SweepTask,
    failed_line,
    load_sweep_problem,
    run_mc_task,
    run_plan_task,
)

__all__ = ['BLAS_ENVIRON', 'FILTER_COST', 'PLANNER_COST', 'PLAN_PRIORITY', 'SweepOutcome',
           'mc_priority', 'plan_priority', 'run_sweep', 'sweep_client']

#: Environment of every local worker process, set before it starts (one BLAS thread: the
#: workers are the parallelism, and the numbers do not depend on a thread count).
BLAS_ENVIRON: Dict[str, str] = {'OMP_NUM_THREADS': '1', 'OPENBLAS_NUM_THREADS': '1',
                                'MKL_NUM_THREADS': '1'}


@contextlib.contextmanager
def sweep_client(workers: Optional[int] = 2, scheduler: Optional[str] = None,
                 timeout: float = 120.0) -> Iterator[Any]:
    """Yield a Dask client: a new ``LocalCluster`` of ``workers`` processes, or ``scheduler``.

    The local cluster has ``workers`` worker processes with one thread each
    (``processes=True``, ``threads_per_worker=1``), :data:`BLAS_ENVIRON` in each, Dask's
    HTTP endpoints on a free local port; it is closed on exit. With ``scheduler``
    (``tcp://host:8786``) the client connects to that cluster (waiting at most ``timeout``
    s) and leaves it running on exit.
    """
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        client = Client(scheduler, timeout=timeout)
        try:
            yield client
        finally:
            client.close()
        return
    if workers is None or int(workers) < 1:
        raise ValueError(f'workers: {workers!r}: must be an integer >= 1')
    environ = dict(dask.config.get('distributed.nanny.pre-spawn-environ', {}) or {})
    environ.update(BLAS_ENVIRON)
    with dask.config.set({'distributed.nanny.pre-spawn-environ': environ}):
        with LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                          dashboard_address='127.0.0.1:0', silence_logs=logging.CRITICAL,
                          death_timeout=timeout) as cluster, \
                Client(cluster, timeout=timeout) as client:
            client.wait_for_workers(int(workers), timeout=timeout)
            yield client


@dataclass
class SweepOutcome:
    """What a :func:`run_sweep` call did.

    Attributes
    ----------
    ran : list of str
        Keys run now, in the order they finished.
    skipped : list of str
        Keys already in the table (not run).
    statuses : dict
        ``{status: count}`` of the lines written now.
    elapsed : float
        Wall time [s].
    """

    ran: List[str] = field(default_factory=list)
    skipped: List[str] = field(default_factory=list)
    statuses: Dict[str, int] = field(default_factory=dict)
    elapsed: float = 0.0


#: Dask priority of the plan tasks (at least): before every Monte Carlo whose plan is made.
PLAN_PRIORITY = 1 << 40

#: Relative cost of a run-step per filter (measured on the diff-drive scenarios, K = 100:
#: the IEKF and the SLR filter take 2.5-3 times the EKF's time; the Gaussian sum about 5 and
#: the particle filter of 4000 particles about 300 times on paper_range, docs/MULTIMODAL.md).
FILTER_COST = {'ekf': 1.0, 'slr': 3.0, 'iekf': 3.0, 'gsf': 5.0, 'pf': 300.0}


def _horizons(scenarios: Any) -> Dict[str, int]:
    """Return ``{scenario: K}`` (1 for a scenario that does not load: its task fails)."""
    out = {}
    for name in scenarios:
        try:
            out[name] = int(load_sweep_problem(name).horizon)
        except Exception:  # the task itself reports why
            out[name] = 1
    return out


#: Relative cost of a plan per planner (per step; the SLSQP objectives are the dearest).
PLANNER_COST = {'initial': 0.0, 'tlqg': 1.0, 'og': 4.0, 'sfim': 4.0, 'lin_aware': 4.0,
                'mirror_aware': 4.0}


def plan_priority(task: SweepTask, horizons: Dict[str, int]) -> int:
    """Return the Dask priority of a plan: above every Monte Carlo, the dearest first.

    :data:`PLAN_PRIORITY` + ``K² × PLANNER_COST[planner]``: the long horizons' OG, SFIM and
    lin_aware plans, the sweep's critical path, start first. The order changes no number.
    """
    k = horizons.get(task.scenario, 1)
    return PLAN_PRIORITY + int(k * k * PLANNER_COST.get(task.planner, 1.0))


def mc_priority(task: SweepTask, horizons: Dict[str, int]) -> int:
    """Return the Dask priority of a Monte Carlo: its estimated cost, longest first.

    ``K × runs × FILTER_COST[filter]`` (× 20 when it replans): the longest tasks start first
    so that the last ones to finish are short (less idle time on the other workers at the
    end). The order changes no number.
    """
    cost = (horizons.get(task.scenario, 1) * max(1, task.runs)
            * FILTER_COST.get(task.filter, 1.0) * (1.0 if task.replan == 'none' else 20.0))
    return int(min(cost, PLAN_PRIORITY - 1))


def run_sweep(client: Any, tasks: Sequence[SweepTask], output: os.PathLike,
              progress: bool = True, retry_failed: bool = False,
              timeout: Optional[float] = None) -> SweepOutcome:
    """Run the tasks not yet in ``output/results.jsonl`` on ``client``; append their lines.

    Parameters
    ----------
    client : distributed.Client
        From :func:`sweep_client` (or any client whose workers import ``og_planner``).
    tasks : sequence of SweepTask
        :func:`~og_planner.sweep.tasks.sweep_tasks`; the plan task of every Monte Carlo is
        run (or read from the table) whether or not it is listed.
    output : path-like
        The sweep's folder (made when missing).
    progress : bool, optional
        A tqdm bar over the tasks to run, on stderr.
    retry_failed : bool, optional
        Also run the keys whose line in the table has ``status: failed``.
    timeout : float, optional
        Give up (``TimeoutError``) when the tasks are not all finished after this many
        seconds; the lines written until then stay (a later call resumes). Default: no limit.

    Returns
    -------
    SweepOutcome

    Raises
    ------
    OSError
        Another sweep is writing to ``output`` (:class:`~og_planner.sweep.results.ResultsWriter`).
    """
    t0 = time.perf_counter()
    writer = ResultsWriter(output)  # first: it refuses a folder another sweep writes to
    try:
        return _run(client, tasks, output, progress, retry_failed, timeout, writer, t0)
    finally:
        writer.close()


def _run(client: Any, tasks: Sequence[SweepTask], output: os.PathLike, progress: bool,
         retry_failed: bool, timeout: Optional[float], writer: ResultsWriter,
         t0: float) -> SweepOutcome:
    from distributed import as_completed
    from tqdm import tqdm

    done = read_results(output)

    def finished(key: str) -> bool:
        line = done.get(key)
        return line is not None and not (retry_failed and line.get('status') == 'failed')

    unique = list({t.key: t for t in tasks}.values())
    todo = [t for t in unique if not finished(t.key)]
    outcome = SweepOutcome(skipped=[t.key for t in unique if finished(t.key)])
    horizons = _horizons({t.scenario for t in todo})
    plans: Dict[str, Any] = {}  # plan key -> its line (from the table) or its future
    meta: Dict[str, SweepTask] = {}
    futures = []
    for task in todo:
        plan = task.plan_task
        if plan.key in plans:
            continue
        if finished(plan.key):
            plans[plan.key] = done[plan.key]
        else:
            fut = client.submit(run_plan_task, plan, key=plan.key, pure=False,
                                priority=plan_priority(plan, horizons))
            plans[plan.key] = fut
            meta[fut.key] = plan
            futures.append(fut)
    for task in todo:
        if task.is_plan:
            continue
        fut = client.submit(run_mc_task, task, plans[task.plan_task.key], key=task.key,
                            pure=False, priority=mc_priority(task, horizons))
        meta[fut.key] = task
        futures.append(fut)
    with tqdm(total=len(futures), unit='task', file=sys.stderr, disable=not progress,
              desc='og-bench') as bar:
        for fut in as_completed(futures, timeout=timeout):
            task = meta[fut.key]
            try:
                line = fut.result()
            except Exception as exc:  # Dask's failure becomes a line
                line = failed_line(task, exc)
            writer.write(line)
            status = str(line.get('status'))
            outcome.ran.append(task.key)
            outcome.statuses[status] = outcome.statuses.get(status, 0) + 1
            bar.set_postfix_str(task.key, refresh=False)
            bar.update(1)
            fut.release()
    outcome.elapsed = time.perf_counter() - t0
    return outcome
