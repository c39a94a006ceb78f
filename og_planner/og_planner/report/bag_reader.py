"""A recorded bag into a :class:`~og_planner.report.records.RunRecord`: read → match → evaluate.

:func:`record_from_bag` is the pipeline of ``og-report``, one module per stage:

1. **read**: every message of the bag (:func:`og_planner.bag.contents.read_bag`; it never
   writes into the bag unless
   ``repair='in_place'`` is asked for: an unfinished recording is read from a repaired
   temporary copy), decoded into plain data (:mod:`og_planner.report.bag_read`,
   :func:`~og_planner.report.bag_read.recorded_run`: plans, replans, run info, beliefs,
   truths, events);
2. **match** (:mod:`og_planner.report.bag_matching`): run info ↔ plans, plans ↔
   executions and truths (:mod:`og_planner.report.bag_executions` states the rule), the
   run record (:func:`~og_planner.report.bag_matching.match_run`);
3. **evaluate** (:func:`evaluate`): the Monte Carlo of every plan with the recorded seeds
   (with the EKF, the IEKF and the filter its promise assumes), the promise verdicts and,
   when asked for, the seed-block checks
   (:func:`og_planner.report.records.run_monte_carlo`).
"""
from __future__ import annotations

import os
from typing import Optional

from og_planner.bag.contents import BagContents, read_bag
from og_planner.report.bag_matching import match_run
from og_planner.report.bag_read import recorded_run
from og_planner.report.records import RunRecord, run_monte_carlo

__all__ = ['evaluate', 'record_from_bag', 'record_from_contents']


def evaluate(record: RunRecord, progress: bool = False) -> RunRecord:
    """Fill in the Monte Carlo and the promise verdicts of every plan; return ``record``.

    The one place the bag pipeline runs the Monte Carlo
    (:func:`og_planner.report.records.run_monte_carlo`: every plan with each of its
    filters, ``record.monte_carlo_runs`` runs from ``record.seeds['monte_carlo']``,
    checked against ``record.seed_blocks`` further seed blocks), with a progress bar over
    the plans × filters when ``progress``.
    """
    run_monte_carlo(record, progress)
    return record


def record_from_bag(path: os.PathLike, runs: Optional[int] = None, progress: bool = False,
                    repair: str = 'copy', seed_blocks: int = 0) -> RunRecord:
    """Rebuild a run record from a recorded bag and re-run its Monte Carlo.

    Reads (topics relative, any namespace): ``planned_trajectory`` (the plans, in order;
    revisions >= 1 are replans), ``run_info`` (:func:`make_run_info`: scenario, seeds,
    Monte-Carlo runs, LQR weights, solver statistics), ``executed_belief`` (the executed
    beliefs; the ``execute`` action feedback when it is absent), ``execution_events`` and
    ``ground_truth_state`` (the truth, split at step 0, resets without steps dropped).
    With events every execution is reported (:attr:`RunRecord.executions`), matched to
    its plan by id (:func:`~og_planner.report.bag_executions.executions_by_identity`);
    without, executions and truths are matched to the executed plans in order. The first
    execution of each plan is also the plan's ``executed_*``.

    Parameters
    ----------
    path : path-like
        The bag directory.
    runs : int, optional
        Monte-Carlo runs (default: run_info's, else
        :data:`~og_planner.core.evaluation.monte_carlo.DEFAULT_RUNS`).
    progress : bool, optional
    repair : str, optional
        What to do with an unfinished recording
        (:data:`~og_planner.bag.contents.REPAIR_MODES`): ``copy`` (default: report from
        a repaired temporary copy, the bag untouched), ``in_place`` (repair the bag itself
        first, as ``og-bag-repair``), ``never``. The report notes a repair.
    seed_blocks : int, optional
        Check every Monte Carlo against this many further independent seed blocks
        (:attr:`~og_planner.report.records.RunRecord.seed_blocks`; default 0: none).

    Returns
    -------
    RunRecord

    Raises
    ------
    og_planner.bag.errors.BagError
        Missing, empty, corrupt or foreign bag, or an unfinished one with nothing to
        recover.
    ReportError
        A readable bag without plans, or with a bad run_info / plan message.
    """
    return record_from_contents(read_bag(path, repair), runs, progress, seed_blocks)


def record_from_contents(contents: BagContents, runs: Optional[int] = None,
                         progress: bool = False, seed_blocks: int = 0) -> RunRecord:
    """Decode, match and evaluate a bag's messages (:func:`record_from_bag` after its read).

    Parameters
    ----------
    contents : BagContents
        What :func:`og_planner.bag.contents.read_bag` read.
    runs : int, optional
        Monte-Carlo runs (default: run_info's, else
        :data:`~og_planner.core.evaluation.monte_carlo.DEFAULT_RUNS`).
    progress : bool, optional
    seed_blocks : int, optional
        As for :func:`record_from_bag`.

    Returns
    -------
    RunRecord

    Raises
    ------
    ReportError
        A bag without plans, or with a bad run_info / plan message.
    """
    record = match_run(recorded_run(contents), runs)
    record.seed_blocks = int(seed_blocks)
    return evaluate(record, progress)
