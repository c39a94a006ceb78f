"""Solves in worker processes: a small warm pool, a bounded queue, cancel and a backstop.

The planner node (:mod:`og_planner.planner.node`) never solves in its own process. A
:class:`WorkerPool` keeps ``workers`` solver processes, warm (the core imported) and
ready before the node says ``ready``. Each is a fresh interpreter,
``python -m og_planner.planner.worker`` (spawned: ``subprocess`` execs, so a process that
runs DDS threads is never forked; unlike ``multiprocessing``'s ``spawn`` context it does
not re-run the parent's main script, which would import rclpy into every worker), talking
over a socket pair wrapped in a :class:`multiprocessing.connection.Connection` (pickled
jobs and results). A request

1. is *admitted* (:meth:`WorkerPool.admit`) while fewer than ``workers + max_queued``
   requests are running or waiting; beyond that it is refused at once
   (:class:`Busy`, counted);
2. waits its turn (FIFO) for a free worker, then is sent to it (:meth:`WorkerPool.run`);
   while the worker solves, its progress (one dict per solver iteration:
   ``iteration``, ``objective``, ``kkt_error``, ``elapsed``; sent at most every
   :data:`PROGRESS_PERIOD` s) is handed to the caller's ``progress`` callback;
3. ends with an :class:`Outcome`: the core's result, or the core's exception (its type
   and message), or — the worker is then killed and replaced — ``canceled`` (the
   caller's ``cancelled()`` turned true), ``time_limit`` (the solve overran its time
   limit by more than :func:`backstop_delay`: 4 % + 15 ms), ``stopped`` (the pool stops) or ``died``
   (the worker exited: the OOM killer, a crash; the exit code is in the message).

Each worker limits its own address space (``resource.setrlimit(RLIMIT_AS)``,
``memory_limit`` bytes; 0 = none), so a solve that outgrows it ends in the worker's
``MemoryError`` (reported, the worker replaced) instead of taking the machine's memory;
it ignores SIGINT (the node stops it) and dies with the node (``PR_SET_PDEATHSIG``).

:class:`PlanJob`, :func:`run_job` (what a worker does with a job) and the worker's main are
:mod:`og_planner.planner.worker`; both modules import the core only, no rclpy, so a worker
stays small.
"""
from __future__ import annotations

import collections
import math
import multiprocessing.connection
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Deque, Dict, List, Optional

from og_planner.planner import worker as plan_worker
from og_planner.planner.worker import (
    PlanJob,
)

__all__ = [
    'READY_TIMEOUT',
    'Busy',
    'Outcome',
    'WorkerPool',
    'WorkerStartError',
    'backstop_delay',
]

#: How long a worker may take to start (interpreter, imports) [s].
READY_TIMEOUT = 120.0
#: How often a waiting request checks cancel, stop and its deadline [s].
POLL_PERIOD = 0.01
#: The node abandons a solve ``TIME_LIMIT_SLACK[0] * time_limit + TIME_LIMIT_SLACK[1]`` s
#: after its time limit, counted from the request's arrival without its wait for a worker
#: (the rest of the 10 % + 50 ms the answer may take is for ending the worker and
#: answering: ≈ 10-40 ms measured on a loaded 2-core machine).
TIME_LIMIT_SLACK = (0.04, 0.015)
#: How long a stopping pool waits for a terminated worker before SIGKILL [s].
TERMINATE_TIMEOUT = 0.3

#: Environment variables that set the BLAS thread count of a worker (to 1, unless set).
BLAS_THREAD_VARIABLES = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')


class WorkerStartError(RuntimeError):
    """A solver worker did not start.

    It exited, timed out or could not solve the smallest problem
    (:func:`og_planner.planner.worker.warm_up`) within its memory limit.
    """


def backstop_delay(time_limit: Optional[float]) -> Optional[float]:
    """Seconds after dispatch at which the node abandons a solve (None: no time limit)."""
    if time_limit is None or time_limit <= 0:
        return None
    return (1.0 + TIME_LIMIT_SLACK[0]) * float(time_limit) + TIME_LIMIT_SLACK[1]


# -- the node side ---------------------------------------------------------------------------

class Busy(Exception):  # noqa: N818 - a refusal, not an error
    """The pool is full: ``running`` solves and ``queued`` waiting requests."""

    def __init__(self, running: int, queued: int, workers: int, max_queued: int) -> None:
        super().__init__(f'{running} solves running and {queued} queued (solver_workers = '
                         f'{workers}, max_queued_requests = {max_queued})')


@dataclass
class Outcome:
    """How a request ended.

    Attributes
    ----------
    kind : str
        ``"result"``, ``"error"``, ``"canceled"``, ``"time_limit"``, ``"stopped"`` or
        ``"died"``.
    result : PlanResult, optional
        For ``"result"``.
    error_type, message : str
        For ``"error"`` (the core's exception) and the others (what happened).
    problem_error : bool
        The worker's exception was a :class:`~og_planner.core.models.errors.ProblemError`.
    field_name : str, optional
        Its field.
    iterations : int
        For ``"time_limit"``: the last solver iteration the worker reported (0: none).
    solve_time : float
        For ``"time_limit"``: seconds from the dispatch to the worker until it was stopped.
    """

    kind: str
    result: Any = None
    error_type: str = ''
    message: str = ''
    problem_error: bool = False
    field_name: Optional[str] = None
    iterations: int = 0
    solve_time: float = 0.0


@dataclass(eq=False)
class _Worker:
    process: Any
    conn: Any
    ready: bool = False
    pid: Optional[int] = None


@dataclass(eq=False)
class Ticket:
    """An admitted request (from :meth:`WorkerPool.admit`, given to :meth:`WorkerPool.run`)."""

    number: int


class _Process:
    """The few ``multiprocessing.Process`` methods the pool uses, over a ``Popen``."""

    def __init__(self, popen: subprocess.Popen) -> None:
        self.popen = popen
        self.pid = popen.pid

    def is_alive(self) -> bool:
        return self.popen.poll() is None

    @property
    def exitcode(self) -> Optional[int]:
        return self.popen.poll()

    def join(self, timeout: Optional[float] = None) -> None:
        try:
            self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            pass

    def terminate(self) -> None:
        self.popen.terminate()

    def kill(self) -> None:
        self.popen.kill()


class WorkerPool:
    """A pool of solver processes with a bounded FIFO queue (module docstring).

    Parameters
    ----------
    workers : int
        Number of worker processes (>= 1).
    max_queued : int
        Requests that may wait for a worker (>= 0); one more is refused (:class:`Busy`).
    memory_limit : int
        ``RLIMIT_AS`` of each worker [bytes]; 0 = none.
    """

    def __init__(self, workers: int, max_queued: int, memory_limit: int) -> None:
        self.workers = int(workers)
        self.max_queued = int(max_queued)
        self.memory_limit = int(memory_limit)
        self._cond = threading.Condition()
        self._free: List[_Worker] = []
        self._all: List[_Worker] = []
        self._busy: set = set()
        self._waiting: Deque[Ticket] = collections.deque()
        self._running = 0
        self._numbers = 0
        self._stopped = False
        #: Counters for /diagnostics.
        self.counts = {'busy refusals': 0, 'canceled': 0, 'worker restarts': 0,
                       'time-limit kills': 0, 'worker deaths': 0}

    # -- life cycle ---------------------------------------------------------------------
    def start(self, timeout: float = READY_TIMEOUT) -> None:
        """Start the workers and wait until each is ready (imports done).

        Raises
        ------
        WorkerStartError
            A worker did not become ready within ``timeout`` s, exited, or could not solve
            the smallest problem (its memory limit is named).
        """
        with self._cond:
            for _ in range(self.workers):
                worker = self._spawn()
                self._all.append(worker)
                self._free.append(worker)
        deadline = time.monotonic() + timeout
        for worker in list(self._all):
            self._wait_ready(worker, deadline)

    def _spawn(self) -> _Worker:
        ours, theirs = socket.socketpair()
        env = dict(os.environ)
        # The worker imports og_planner from where this process does (tests add the
        # source tree to sys.path).
        env['PYTHONPATH'] = os.pathsep.join(p for p in sys.path if p)
        # One BLAS thread per worker: the workers are the parallelism. Several OpenBLAS
        # threads per worker on a loaded 2-core machine made a 320 x 320 Cholesky take up
        # to 0.8 s (median 0.8 ms); with one thread the worst case was 6 ms.
        for name in BLAS_THREAD_VARIABLES:
            env.setdefault(name, '1')
        try:
            popen = subprocess.Popen(
                [sys.executable, '-m', plan_worker.__name__, '--fd', str(theirs.fileno()),
                 '--parent', str(os.getpid()), '--memory-limit', str(self.memory_limit)],
                pass_fds=(theirs.fileno(),), env=env, stdin=subprocess.DEVNULL,
                close_fds=True)
        finally:
            theirs.close()
        conn = multiprocessing.connection.Connection(ours.detach())
        return _Worker(process=_Process(popen), conn=conn)

    def _limit_hint(self) -> str:
        if self.memory_limit <= 0:
            return ''
        return (f'; worker_memory_limit = {self.memory_limit} bytes may be too small for '
                'the smallest solve')

    def _wait_ready(self, worker: _Worker, deadline: float) -> None:
        """Wait for the worker's ``ready``; raise :class:`WorkerStartError` saying why not."""
        while not worker.ready:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not worker.process.is_alive() and not worker.conn.poll():
                if worker.process.is_alive():
                    _end(worker)
                raise WorkerStartError(
                    f'solver worker {worker.process.pid} not ready in time (exit code '
                    f'{worker.process.exitcode})'
                    + self._limit_hint())
            if worker.conn.poll(min(remaining, 0.1)):
                try:
                    message = worker.conn.recv()
                except (EOFError, OSError):
                    worker.process.join(timeout=1.0)
                    raise WorkerStartError(
                        f'solver worker {worker.process.pid} exited while starting (exit '
                        f'code {worker.process.exitcode})' + self._limit_hint()) from None
                if message[0] == 'ready':
                    worker.ready, worker.pid = True, int(message[1])
                elif message[0] == 'failed':
                    _end(worker)
                    raise WorkerStartError(
                        f'solver worker {worker.process.pid} could not start: {message[2]}'
                        + self._limit_hint())

    def stop(self) -> None:
        """Stop: waiting and running requests end ``stopped``; every worker is ended.

        SIGTERM, then SIGKILL after :data:`TERMINATE_TIMEOUT` s. Idempotent.
        """
        with self._cond:
            self._stopped = True
            workers, self._all, self._free = list(self._all), [], []
            self._cond.notify_all()
        for worker in workers:
            _end(worker)

    def pids(self) -> List[int]:
        """Process ids of the current workers."""
        with self._cond:
            return [w.process.pid for w in self._all]

    def busy_pids(self) -> List[int]:
        """Process ids of the workers solving (or about to solve) a request."""
        with self._cond:
            return [w.process.pid for w in self._busy]

    def status(self) -> Dict[str, int]:
        """Counters and the current queue: ``running``, ``queued`` plus :attr:`counts`."""
        with self._cond:
            return {'running': self._running, 'queued': len(self._waiting),
                    'workers': len(self._all), **self.counts}

    # -- requests -----------------------------------------------------------------------
    def admit(self) -> Ticket:
        """Admit a request, or raise :class:`Busy` (counted) when the pool is full."""
        with self._cond:
            if self._running + len(self._waiting) >= self.workers + self.max_queued:
                self.counts['busy refusals'] += 1
                raise Busy(self._running, len(self._waiting), self.workers, self.max_queued)
            self._numbers += 1
            ticket = Ticket(self._numbers)
            self._waiting.append(ticket)
            return ticket

    def release(self, ticket: Ticket) -> None:
        """Give up an admitted ticket that will not :meth:`run` (idempotent)."""
        with self._cond:
            if ticket in self._waiting:
                self._waiting.remove(ticket)
                self._cond.notify_all()

    def run(self, ticket: Ticket, job: PlanJob, *,
            progress: Optional[Callable[[Dict[str, Any]], None]] = None,
            cancelled: Callable[[], bool] = lambda: False,
            stopping: Callable[[], bool] = lambda: False,
            on_dispatch: Optional[Callable[[], None]] = None,
            spent: float = 0.0) -> Outcome:
        """Wait for a worker, solve ``job`` there and return the :class:`Outcome`.

        Parameters
        ----------
        ticket : Ticket
            From :meth:`admit`.
        job : PlanJob
        progress : callable, optional
            Called (in this thread) with each progress dict of the worker.
        cancelled, stopping : callable, optional
            Polled every :data:`POLL_PERIOD` s; true: the solve is abandoned (the worker
            killed and replaced), ``canceled`` / ``stopped``.
        on_dispatch : callable, optional
            Called once the job is handed to a worker.
        spent : float, optional
            Seconds the caller already spent on the request before :meth:`admit`
            (validation); the time-limit backstop (:func:`backstop_delay`, counted from
            dispatch: the wait for a worker is not part of the limit) is shortened by it.
        """
        worker = self._acquire(ticket, cancelled, stopping)
        if isinstance(worker, Outcome):
            return worker
        replace = True  # unless the worker answered: an exception here abandons its job
        try:
            if on_dispatch is not None:
                on_dispatch()
            outcome, replace = self._solve(worker, ticket, job, progress, cancelled, stopping,
                                           spent)
            return outcome
        finally:
            self._give_back(worker, replace)

    def _acquire(self, ticket: Ticket, cancelled: Callable[[], bool],
                 stopping: Callable[[], bool]) -> Any:
        with self._cond:
            while True:
                if self._stopped or stopping():
                    self._waiting.remove(ticket)
                    self._cond.notify_all()
                    return Outcome('stopped', message='the planner is stopping')
                if cancelled():
                    self._waiting.remove(ticket)
                    self.counts['canceled'] += 1
                    self._cond.notify_all()
                    return Outcome('canceled', message='canceled while queued (not solved)')
                if self._free and self._waiting[0] is ticket:
                    self._waiting.popleft()
                    worker = self._pick_free()
                    self._busy.add(worker)
                    self._running += 1
                    self._cond.notify_all()
                    break
                self._cond.wait(POLL_PERIOD * 5)
        if not worker.process.is_alive():
            # It died while idle (e.g. the OOM killer, a kill): use a fresh one.
            with self._cond:
                self.counts['worker deaths'] += 1
            _end(worker)
            worker = self._replace(worker)
            with self._cond:
                self._busy.add(worker)
        if not worker.ready:
            try:
                self._wait_ready(worker, time.monotonic() + READY_TIMEOUT)
            except RuntimeError as err:
                self._give_back(worker, True)
                return Outcome('died', message=str(err))
        return worker

    def _pick_free(self) -> _Worker:
        """Take a free worker, a ready one if there is (a replacement may still start)."""
        for worker in self._free:
            if not worker.ready:
                try:
                    if worker.conn.poll(0):
                        message = worker.conn.recv()
                        if message[0] == 'ready':
                            worker.ready, worker.pid = True, int(message[1])
                except (EOFError, OSError):
                    continue  # dead: _acquire replaces it if it is the one taken
            if worker.ready:
                self._free.remove(worker)
                return worker
        return self._free.pop(0)

    def _give_back(self, worker: _Worker, replace: bool) -> None:
        """Return ``worker`` to the free list, or end it and put a fresh one in its place."""
        if replace:
            _end(worker)
        with self._cond:
            self._running = max(0, self._running - 1)
            if self._stopped:
                if not replace:
                    _end(worker)
                self._cond.notify_all()
                return
            self._free.append(self._replace(worker) if replace else worker)
            self._busy.discard(worker)
            self._cond.notify_all()

    def _replace(self, worker: _Worker) -> _Worker:
        """Put a freshly spawned worker in the place of ``worker`` (ended by the caller)."""
        fresh = self._spawn()
        with self._cond:
            if worker in self._all:
                self._all.remove(worker)
            self._busy.discard(worker)
            self.counts['worker restarts'] += 1
            self._all.append(fresh)
        return fresh

    def _solve(self, worker: _Worker, ticket: Ticket, job: PlanJob,
               progress: Optional[Callable[[Dict[str, Any]], None]],
               cancelled: Callable[[], bool], stopping: Callable[[], bool], spent: float):
        """Send the job and wait for its end: ``(outcome, replace_the_worker)``."""
        outcome, replace = self._await(worker, ticket, job, progress, cancelled, stopping,
                                       spent)
        if outcome.kind == 'died' and (stopping() or self._stopped):
            # Ended by stop(): that is the outcome, not a death.
            return Outcome('stopped', message='the planner is stopping'), True
        return outcome, replace

    def _await(self, worker: _Worker, ticket: Ticket, job: PlanJob,
               progress: Optional[Callable[[Dict[str, Any]], None]],
               cancelled: Callable[[], bool], stopping: Callable[[], bool], spent: float):
        dispatched = time.monotonic()
        try:
            worker.conn.send((ticket.number, job))
        except (BrokenPipeError, EOFError, OSError) as err:
            return self._died(worker, f'{type(err).__name__}: {err}'), True
        delay = backstop_delay(job.time_limit)
        deadline = None if delay is None else dispatched + max(0.0, delay - spent)
        iteration = 0  # the last one the worker reported
        while True:
            if stopping() or self._stopped:
                return Outcome('stopped', message='the planner is stopping'), True
            if cancelled():
                with self._cond:
                    self.counts['canceled'] += 1
                return Outcome('canceled', message='canceled during the solve'), True
            if deadline is not None and time.monotonic() > deadline:
                with self._cond:
                    self.counts['time-limit kills'] += 1
                elapsed = time.monotonic() - dispatched
                return Outcome('time_limit', message=(
                    f'the solve overran time_limit = {job.time_limit:g} s and was stopped '
                    f'after {elapsed:.3g} s ({iteration} iterations): no plan was produced'),
                    iterations=iteration, solve_time=elapsed), True
            try:
                if not worker.conn.poll(POLL_PERIOD):
                    if not worker.process.is_alive() and not worker.conn.poll():
                        return self._died(worker, 'no answer'), True
                    continue
                message = worker.conn.recv()
            except (EOFError, OSError) as err:
                return self._died(worker, f'{type(err).__name__}'), True
            kind, number = message[0], message[1]
            if number != ticket.number:
                continue  # pragma: no cover - a late message of an earlier job
            if kind == 'progress':
                iteration = _iteration(message[2], iteration)
                if progress is not None:
                    progress(message[2])
                continue
            if kind == 'result':
                return Outcome('result', result=message[2]), False
            _, _, type_name, text, problem_error, field_name = message
            # After a MemoryError the worker's heap is suspect: replace it.
            return (Outcome('error', error_type=type_name, message=text,
                            problem_error=bool(problem_error), field_name=field_name),
                    type_name == 'MemoryError')

    def _died(self, worker: _Worker, what: str) -> Outcome:
        worker.process.join(timeout=1.0)
        code = worker.process.exitcode
        with self._cond:
            if not self._stopped:
                self.counts['worker deaths'] += 1
        if code is not None and code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f'signal {-code}'
            reason = f'killed by {name}' + (
                ' (e.g. by the OOM killer: out of memory)' if -code == signal.SIGKILL else '')
        else:
            reason = f'exit code {code}'
        return Outcome('died', message=f'the solver worker died ({reason}; {what}); it was '
                                       'replaced, no plan was produced')


def _iteration(info: Dict[str, Any], last: int) -> int:
    """Return the iteration of a worker's progress report (``last`` when it has none)."""
    value = info.get('iteration')
    if isinstance(value, (int, float)) and math.isfinite(value) and 0 <= value < 2**32:
        return max(last, int(value))
    return last


def _end(worker: _Worker) -> None:
    """End a worker process: SIGTERM, then SIGKILL; close its pipe."""
    process = worker.process
    try:
        if process.is_alive():
            process.terminate()
            process.join(TERMINATE_TIMEOUT)
            if process.is_alive():
                process.kill()
                process.join(1.0)
        else:
            process.join(0.1)
    except (OSError, ValueError, AssertionError):  # pragma: no cover - already closed
        pass
    try:
        worker.conn.close()
    except OSError:  # pragma: no cover
        pass
