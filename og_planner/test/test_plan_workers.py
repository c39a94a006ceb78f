"""The worker protocol of :mod:`og_planner.planner.workers`, without ROS.

:func:`~og_planner.planner.worker.serve_jobs` runs in a thread of this process over a socket
pair, with the core's ``optimizer.plan`` replaced by one that reports progress as the
core's ``progress`` contract says (a dict per iteration, exceptions propagate): the
worker forwards it throttled, a missing KKT error as NaN, then the result. The pool
itself (real worker processes) is exercised through the node in ``test_planner_workers.py``.
"""
from __future__ import annotations

import math
import socket
import threading
from multiprocessing.connection import Connection

import pytest

from og_planner.planner import workers as plan_workers
from og_planner.core.planning import optimizer
from og_planner.core.models.scenarios import load_scenario
from og_planner.planner import worker as plan_worker


def _job(**changes):
    problem = load_scenario('paper_range_squared')
    fields = dict(problem=problem, objective='tlqg', measure=None,
                  initial_controls=problem.initial_guess(), max_iterations=200,
                  time_limit=None)
    fields.update(changes)
    return plan_worker.PlanJob(**fields)


@pytest.fixture
def worker():
    ours, theirs = socket.socketpair()
    node_side, worker_side = Connection(ours.detach()), Connection(theirs.detach())
    thread = threading.Thread(target=plan_worker.serve_jobs, args=(worker_side,),
                              daemon=True)
    thread.start()
    try:
        kind, _pid = node_side.recv()
        assert kind == 'ready'
        yield node_side
    finally:
        node_side.send(None)
        thread.join(timeout=30)
        node_side.close()
        worker_side.close()


def _answers(conn, timeout=60.0):
    out = []
    while True:
        assert conn.poll(timeout), 'no answer from the worker'
        message = conn.recv()
        out.append(message)
        if message[0] != 'progress':
            return out


def test_progress_is_forwarded_throttled_then_the_result(worker, monkeypatch):
    real_plan = optimizer.plan

    def plan_with_progress(*args, progress=None, **kwargs):
        for i in range(1000):  # a burst: at most one message per PROGRESS_PERIOD
            progress({'iteration': i, 'objective': 1.0 / (i + 1), 'kkt_error': None,
                      'elapsed': 1e-6 * i})
        progress({'iteration': 1000, 'objective': 0.5, 'kkt_error': 1e-9, 'elapsed': 0.1})
        return real_plan(*args, **kwargs)

    monkeypatch.setattr(optimizer, 'plan', plan_with_progress)
    assert plan_worker.plan_accepts_progress()
    worker.send((7, _job()))
    answers = _answers(worker)
    progress = [m for m in answers if m[0] == 'progress']
    assert answers[-1][0] == 'result' and answers[-1][1] == 7
    assert answers[-1][2].status == 'converged'
    assert 1 <= len(progress) < 100, len(progress)
    first = progress[0][2]
    assert first['iteration'] == 0.0 and math.isnan(first['kkt_error'])
    assert all(m[1] == 7 for m in progress)


def test_without_progress_support_the_core_is_called_without_it(worker, monkeypatch):
    real_plan = optimizer.plan
    seen = {}

    def plan_without_progress(problem, settings=None, initial_controls=None):
        seen['called'] = True
        return real_plan(problem, settings, initial_controls)

    monkeypatch.setattr(optimizer, 'plan', plan_without_progress)
    assert not plan_worker.plan_accepts_progress()
    worker.send((1, _job()))
    answers = _answers(worker)
    assert [m[0] for m in answers] == ['result'] and seen['called']


def test_errors_are_answered_with_their_type(worker):
    worker.send((3, _job(max_iterations=0)))  # the core refuses it (ProblemError)
    (answer,) = _answers(worker)
    kind, number, type_name, text, problem_error, field = answer
    assert (kind, number, type_name, problem_error) == ('error', 3, 'ProblemError', True)
    assert field == 'max_iterations' and 'max_iterations' in text


def test_backstop_delay():
    assert plan_workers.backstop_delay(None) is None
    assert plan_workers.backstop_delay(0.0) is None
    assert plan_workers.backstop_delay(1.0) == pytest.approx(1.055)
    # Within the promised 10 % + 50 ms for every limit.
    for limit in (1e-3, 0.1, 1.0, 3600.0):
        assert plan_workers.backstop_delay(limit) <= 1.1 * limit + 0.05
