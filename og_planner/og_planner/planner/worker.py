"""The solver worker process: a job, what a worker does with it, and the worker's main.

Started by :class:`og_planner.planner.workers.WorkerPool` as ``python -m og_planner.planner.worker
--fd N --parent PID --memory-limit BYTES``: it limits its address space, ignores SIGINT,
dies with its parent (``PR_SET_PDEATHSIG``), solves the smallest problem once
(:func:`warm_up`: the solver's imports and OpenBLAS's buffers are allocated while the
worker is small, and a limit too small for any solve shows at start-up, not on a
request), then answers :class:`PlanJob` messages over the connection
(:func:`serve_jobs`). Imports the core only, no rclpy.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import inspect
import math
import multiprocessing.connection
import os
import signal
import time
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Optional

import numpy as np

from og_planner.core.planning import optimizer
from og_planner.core.models.errors import ProblemError
from og_planner.core.estimation.regression import DEFAULT_QUADRATURE
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning import plan_result

__all__ = ['PROGRESS_PERIOD', 'WARM_UP_SCENARIO', 'PlanJob', 'main', 'plan_accepts_progress',
           'run_job', 'serve_jobs', 'warm_up', 'worker_main']

#: Smallest interval between two progress messages of a worker [s] (the first is sent).
PROGRESS_PERIOD = 0.05

_PR_SET_PDEATHSIG = 1

#: The problem a worker solves once before it says ready (:func:`warm_up`): the smallest
#: built-in one (K = 7, 3 landmarks).
WARM_UP_SCENARIO = 'paper_range_squared'


@dataclass(frozen=True)
class PlanJob:
    """One validated request: what the core is asked to do (picklable: sent to a worker)."""

    problem: PlanningProblem
    objective: str
    measure: Optional[str]
    initial_controls: np.ndarray
    max_iterations: int
    time_limit: Optional[float]
    quadrature: str = DEFAULT_QUADRATURE
    #: Plan identity (``Plan.Request.plan_id``): empty for a new plan (the node assigns one).
    plan_id: str = ''
    revision: int = 0
    start_step: int = 0


def plan_accepts_progress() -> bool:
    """Whether :func:`og_planner.core.planning.optimizer.plan` takes a ``progress`` callback."""
    try:
        return 'progress' in inspect.signature(optimizer.plan).parameters
    except (TypeError, ValueError):  # pragma: no cover - a builtin without a signature
        return False


def run_job(job: PlanJob, progress: Optional[Callable[[Dict[str, Any]], None]] = None
            ) -> plan_result.PlanResult:
    """Ask the core: evaluate the initial guess (``initial``) or optimize.

    Parameters
    ----------
    job : PlanJob
    progress : callable, optional
        Called once per solver iteration with ``{"iteration", "objective", "kkt_error",
        "elapsed"}`` where the core supports it (:func:`plan_accepts_progress`); its
        exceptions propagate.
    """
    if job.objective == 'initial':
        return plan_result.evaluate(job.problem, job.initial_controls)
    extra = {'progress': progress} if progress is not None and plan_accepts_progress() else {}
    settings = optimizer.PlanSettings(job.objective, job.measure,
                                      max_iterations=job.max_iterations,
                                      time_limit=job.time_limit, quadrature=job.quadrature)
    return optimizer.plan(job.problem, settings, job.initial_controls, **extra)


def warm_up() -> None:
    """Solve :data:`WARM_UP_SCENARIO` once (T-LQG and an evaluation), discarding the results.

    The first solve imports the solver's modules (scipy) and makes OpenBLAS allocate its
    buffers; under an address-space limit too small for that, OpenBLAS exits the process
    or retries forever ("Memory allocation still failed after 10 retries"), and numpy
    raises ``MemoryError``. Doing it before ``ready`` turns all three into a worker that
    does not start (the node refuses to start, naming ``worker_memory_limit``) instead of
    a request that dies or is never answered.
    """
    from og_planner.core.models.scenarios import load_scenario
    problem = load_scenario(WARM_UP_SCENARIO)
    for objective in ('tlqg', 'initial'):
        run_job(PlanJob(problem, objective, None, problem.initial_guess(), 50, None))


def _limit_memory(limit: int) -> None:
    if limit > 0:
        import resource
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        cap = limit if hard == resource.RLIM_INFINITY else min(limit, hard)
        resource.setrlimit(resource.RLIMIT_AS, (cap, hard))


def _die_with_parent(parent_pid: int) -> None:
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass
    if os.getppid() != parent_pid:
        os._exit(1)


def main(argv: Optional[List[str]] = None) -> None:
    """``python -m og_planner.planner.worker --fd N --parent PID --memory-limit BYTES``."""
    import argparse
    parser = argparse.ArgumentParser(description='og_planner solver worker (started by '
                                                 'the planner node)')
    parser.add_argument('--fd', type=int, required=True)
    parser.add_argument('--parent', type=int, required=True)
    parser.add_argument('--memory-limit', type=int, default=0)
    args = parser.parse_args(argv)
    worker_main(multiprocessing.connection.Connection(args.fd), args.parent, args.memory_limit)


def _number(value: Any) -> float:
    """``float(value)``, NaN for anything that is not a number (e.g. a ``None`` KKT error)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def worker_main(conn: Any, parent_pid: int, memory_limit: int) -> None:
    """Body of a worker process: answer jobs from ``conn`` until it closes or sends None.

    Messages to the node: ``("ready", pid)`` once (``("failed", pid, reason)`` when
    :func:`warm_up` runs out of memory), then per job ``("progress", id, dict)``
    and finally ``("result", id, PlanResult)`` or ``("error", id, type_name, text,
    is_problem_error, field)``.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent_pid)
    _limit_memory(memory_limit)
    try:
        warm_up()
    except MemoryError as err:
        conn.send(('failed', os.getpid(), f'MemoryError while solving the smallest problem: '
                                          f'{err}'))
        return
    serve_jobs(conn)


def serve_jobs(conn: Any) -> None:
    """Send ``("ready", pid)``, then answer the jobs from ``conn`` (:func:`worker_main`)."""
    conn.send(('ready', os.getpid()))
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        job_id, job = message
        last = [-1.0]

        def progress(info: Dict[str, Any], _id: int = job_id) -> None:
            now = time.monotonic()
            if now - last[0] >= PROGRESS_PERIOD:
                last[0] = now
                conn.send(('progress', _id, {str(k): _number(v) for k, v in info.items()}))
        try:
            try:
                result = run_job(job, progress)
                reply: tuple = ('result', job_id, result)
            except Exception as err:
                reply = ('error', job_id, type(err).__name__, str(err),
                         isinstance(err, ProblemError), getattr(err, 'field', None))
            conn.send(reply)
        except MemoryError as err:  # pickling the result
            conn.send(('error', job_id, 'MemoryError', str(err), False, None))
        except (BrokenPipeError, EOFError, OSError):
            return


if __name__ == '__main__':
    main()
