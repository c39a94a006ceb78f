"""Does a plan hold in execution? Executed Monte-Carlo error against the plan's promise.

A plan promises ``sum_{t=1}^K tr P^+_t``
(:attr:`~og_planner.core.planning.plan_result.PlanResult.planned_P`:
the nominal Riccati evolution for ``tlqg``/``og``/``sfim`` and the initial path, the
linearization-aware covariances for ``lin_aware``). Executed with a filter model (EKF or
iterated EKF) in the closed loop of :func:`~og_planner.core.evaluation.monte_carlo.monte_carlo`, it
delivers ``sum_t tr MSE_t``. The verdict::

    ratio = sum tr MSE / sum tr P^+          promise kept  <=>  ratio <= PROMISE_FACTOR (1.5)

with the percentile-bootstrap interval of the ratio (runs resampled,
:func:`~og_planner.core.estimation.consistency.bootstrap_mean_band`; the planned value is fixed, so
the ratio's interval is the executed interval divided by it).

API: :func:`execute_plan` (one plan, one filter: a
:class:`~og_planner.core.evaluation.monte_carlo.MonteCarloResult`), :func:`promise_verdict` (its
:class:`PromiseVerdict`), :func:`compare_executions` (several plans x filters:
an :class:`ExecutionComparison` with the verdicts and the best executed plan).

No rclpy import here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass, field
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.estimation.filters import check_filter
from og_planner.core.models.errors import ProblemError
from og_planner.core.evaluation.monte_carlo import (
    MonteCarloResult,
    MonteCarloSettings,
    monte_carlo,
)
from og_planner.core.planning.plan_result import PlanResult
from og_planner.core.models.problem import PlanningProblem

__all__ = ["PROMISE_FACTOR", "PromiseVerdict", "ExecutionComparison", "execute_plan",
           "promise_verdict", "compare_executions"]

#: A plan keeps its promise when its executed ``sum tr MSE`` is at most this times the
#: planned ``sum tr P^+``.
PROMISE_FACTOR = 1.5


@dataclass
class PromiseVerdict:
    """Executed against planned for one plan and one filter model.

    Attributes
    ----------
    label : str
        The plan's name (``"initial"``, ``"tlqg"``, ...).
    objective : str
        The plan's objective (``"tlqg"`` for the evaluated initial path).
    filter : str
        ``"ekf"`` or ``"iekf"``.
    planned_sum_trace : float
        ``sum_{t=1}^K tr P^+_t`` promised.
    executed_sum_mse : float
        ``sum_{t=1}^K tr MSE_t`` of the Monte Carlo.
    executed_interval : (float, float)
        Its bootstrap interval (level ``bootstrap_level``).
    ratio : float
        ``executed_sum_mse / planned_sum_trace``.
    ratio_interval : (float, float)
        ``executed_interval / planned_sum_trace``.
    factor : float
        The threshold (:data:`PROMISE_FACTOR`).
    kept : bool
        ``ratio <= factor``.
    kept_surely : bool
        The whole interval is ``<= factor``.
    runs, seed : int
    bootstrap_level : float
    """

    label: str
    objective: str
    filter: str
    planned_sum_trace: float
    executed_sum_mse: float
    executed_interval: Tuple[float, float]
    ratio: float
    ratio_interval: Tuple[float, float]
    factor: float
    kept: bool
    kept_surely: bool
    runs: int
    seed: int
    bootstrap_level: float

    def to_dict(self) -> Dict[str, Any]:
        """JSON-able fields."""
        d = asdict(self)
        d["executed_interval"] = list(self.executed_interval)
        d["ratio_interval"] = list(self.ratio_interval)
        return d


def _check_factor(factor: float) -> float:
    f = float(factor)
    if not (np.isfinite(f) and f > 0):
        raise ProblemError.for_field("factor", factor, "must be finite and > 0")
    return f


def promise_verdict(mc: MonteCarloResult, *, label: str = "", objective: str = "",
                    factor: float = PROMISE_FACTOR) -> PromiseVerdict:
    """Judge one Monte Carlo: executed ``sum tr MSE`` against its ``planned_P``.

    Parameters
    ----------
    mc : MonteCarloResult
        Executions of a plan (``mc.planned_P`` is the plan's promise).
    label, objective : str, optional
        Names carried into the verdict.
    factor : float, optional
        Threshold of the ratio (default :data:`PROMISE_FACTOR`).

    Returns
    -------
    PromiseVerdict

    Raises
    ------
    ProblemError
        A non-finite or non-positive ``factor``, or a plan promising ``sum tr P^+ <= 0``.
    """
    f = _check_factor(factor)
    planned = mc.sum_planned_trace
    if not (np.isfinite(planned) and planned > 0):
        raise ProblemError.for_field("planned_P", planned, "the planned sum tr P+ must be > 0")
    lo, hi = mc.sum_mse_trace_band
    ratio = mc.sum_mse_trace / planned
    return PromiseVerdict(
        label=str(label), objective=str(objective), filter=mc.filter.name,
        planned_sum_trace=planned, executed_sum_mse=mc.sum_mse_trace,
        executed_interval=(float(lo), float(hi)), ratio=float(ratio),
        ratio_interval=(float(lo / planned), float(hi / planned)), factor=f,
        kept=bool(ratio <= f), kept_surely=bool(hi / planned <= f),
        runs=int(mc.used_runs), seed=int(mc.seed), bootstrap_level=float(mc.bootstrap_level))


def execute_plan(problem: PlanningProblem, plan: PlanResult,
                 settings: Optional[MonteCarloSettings] = None, filter: Any = None, *,
                 progress: bool = False, label: str = "monte carlo") -> MonteCarloResult:
    """Monte Carlo of a plan against its own promise (``plan.planned_P``).

    Parameters
    ----------
    problem : PlanningProblem
    plan : PlanResult
        A :func:`~og_planner.core.planning.optimizer.plan` or ``evaluate`` result with covariances.
    settings : MonteCarloSettings, optional
        Runs, seed, bootstrap and the execution settings (default ``MonteCarloSettings()``);
        their filter is replaced by ``filter``.
    filter : {"ekf", "iekf", "slr"} or FilterSpec, optional
        Default: the plan's own filter model (:attr:`PlanResult.filter`: ``slr`` for
        ``lin_aware``, ``ekf`` otherwise).
    progress, label : optional
        The progress bar (:func:`~og_planner.core.evaluation.monte_carlo.monte_carlo`).

    Returns
    -------
    MonteCarloResult
        The executions of ``plan.states`` / ``plan.controls``, compared with
        ``plan.planned_P``.

    Raises
    ------
    ProblemError
        A plan without covariances (a failed solve), or bad options.
    """
    P = plan.planned_P
    if P is None:
        raise ProblemError.for_field("plan", plan.status, "the plan has no covariances")
    s = MonteCarloSettings() if settings is None else settings
    s = dataclasses.replace(s, execution=dataclasses.replace(
        s.execution, filter=plan.filter if filter is None else filter))
    return monte_carlo(problem, plan.states, plan.controls, P, s, progress=progress, label=label)


@dataclass
class ExecutionComparison:
    """Several plans, each executed with several filter models.

    Attributes
    ----------
    verdicts : list of PromiseVerdict
        One per (plan, filter), in the order given.
    results : dict
        ``{(label, filter): MonteCarloResult}``.
    """

    verdicts: List[PromiseVerdict]
    results: Dict[Tuple[str, str], MonteCarloResult] = field(default_factory=dict)

    @property
    def best(self) -> PromiseVerdict:
        """The (plan, filter) with the lowest executed ``sum tr MSE``."""
        return min(self.verdicts, key=lambda v: v.executed_sum_mse)

    def verdict(self, label: str, filter: str = "ekf") -> PromiseVerdict:
        """Return the verdict of plan ``label`` executed with ``filter``."""
        for v in self.verdicts:
            if v.label == label and v.filter == filter:
                return v
        raise ProblemError.for_field("label", (label, filter), "no such plan and filter")

    def to_dict(self) -> Dict[str, Any]:
        """``{"verdicts": [...], "best": {"label", "filter"}}`` (JSON-able)."""
        b = self.best
        return {"verdicts": [v.to_dict() for v in self.verdicts],
                "best": {"label": b.label, "filter": b.filter}}


def compare_executions(problem: PlanningProblem, plans: Mapping[str, PlanResult],
                       filters: Sequence[Any] = ("ekf", "iekf"),
                       settings: Optional[MonteCarloSettings] = None, *,
                       factor: float = PROMISE_FACTOR,
                       progress: bool = False) -> ExecutionComparison:
    """Execute every plan with every filter model (same seeds: common random numbers).

    Parameters
    ----------
    problem : PlanningProblem
    plans : mapping of str to PlanResult
        ``{label: plan}`` (e.g. ``{"initial": evaluate(...), "tlqg": plan(...), ...}``).
    filters : sequence, optional
        Filter models (names or :class:`~og_planner.core.estimation.filters.FilterSpec`).
    settings : MonteCarloSettings, optional
        Every (plan, filter) uses runs ``seed .. seed + runs - 1`` of these settings (their
        filter replaced by each of ``filters``).
    factor : float, optional
        The verdict's threshold.
    progress : bool, optional
        Progress bars (:func:`~og_planner.core.evaluation.monte_carlo.monte_carlo`).

    Returns
    -------
    ExecutionComparison

    Raises
    ------
    ProblemError
        Bad options or a plan without covariances (before any execution).
    """
    _check_factor(factor)
    for flt in filters:
        check_filter(flt)
    if not plans:
        raise ProblemError.for_field("plans", plans, "no plan to execute")
    for label, p in plans.items():
        if p.planned_P is None:
            raise ProblemError.for_field("plans", label, "the plan has no covariances")
    verdicts: List[PromiseVerdict] = []
    results: Dict[Tuple[str, str], MonteCarloResult] = {}
    for label, p in plans.items():
        for flt in filters:
            mc = execute_plan(problem, p, settings, flt, progress=progress,
                              label=f"{label}/{flt if isinstance(flt, str) else flt.name}")
            v = promise_verdict(mc, label=label, objective=p.objective, factor=factor)
            verdicts.append(v)
            results[(label, v.filter)] = mc
    return ExecutionComparison(verdicts, results)
