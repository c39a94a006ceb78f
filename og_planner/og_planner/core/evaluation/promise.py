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

A plan for a problem with obstacles also promises that at every step the robot is in
collision with probability at most ``delta`` (the problem's ``collision_probability``, the
chance constraint). The executed figure is the Monte Carlo's collision fraction, the
largest per-step fraction of the runs in collision
(:attr:`~og_planner.core.evaluation.monte_carlo.MonteCarloResult.collision_fraction`), with
its simultaneous 95 % Clopper-Pearson interval; the collision promise is broken when the
whole interval lies above ``delta`` (the fraction exceeds it significantly: ``refuted``),
kept surely when the whole interval is ``<= delta`` (``confirmed``), and kept otherwise
(``undecided`` at this number of runs). The verdict combines both promises::

    kept         <=>  ratio <= PROMISE_FACTOR  and  collision fraction not significantly > delta
    kept surely  <=>  ratio interval <= PROMISE_FACTOR  and  collision interval <= delta

(without obstacles the collision part is absent and the verdict is the ratio's alone).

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
        ``ratio <= factor`` (and, with obstacles, the collision promise not broken).
    kept_surely : bool
        The whole interval is ``<= factor`` (and, with obstacles, the collision fraction's
        whole interval ``<= delta``).
    runs, seed : int
    bootstrap_level : float
    collision_probability : float or None
        ``delta`` of the problem (None: no obstacles, no collision promise).
    collision_fraction : float or None
        The executed collision fraction (largest per-step fraction of the runs in
        collision).
    collision_interval : (float, float) or None
        Its simultaneous 95 % Clopper-Pearson interval.
    collision_verdict : str or None
        ``confirmed`` (interval ``<= delta``), ``refuted`` (interval ``> delta``: the
        collision promise is broken) or ``undecided``.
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
    collision_probability: Optional[float] = None
    collision_fraction: Optional[float] = None
    collision_interval: Optional[Tuple[float, float]] = None
    collision_verdict: Optional[str] = None

    @property
    def ratio_kept(self) -> bool:
        """The covariance promise alone: ``ratio <= factor``."""
        return bool(self.ratio <= self.factor)

    @property
    def collision_kept(self) -> Optional[bool]:
        """The collision promise alone: not ``refuted`` (None without obstacles)."""
        return None if self.collision_verdict is None else self.collision_verdict != "refuted"

    def to_dict(self) -> Dict[str, Any]:
        """JSON-able fields (the collision ones only when the problem has obstacles)."""
        d = asdict(self)
        d["executed_interval"] = list(self.executed_interval)
        d["ratio_interval"] = list(self.ratio_interval)
        if self.collision_probability is None:
            for key in ("collision_probability", "collision_fraction", "collision_interval",
                        "collision_verdict"):
                d.pop(key)
        else:
            d["collision_interval"] = [float(v) for v in self.collision_interval]
            d["ratio_kept"] = self.ratio_kept
            d["collision_kept"] = self.collision_kept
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
        With obstacles also the collision promise (module docstring): ``kept`` needs the
        collision fraction not significantly above ``delta``, ``kept_surely`` its whole
        interval ``<= delta``.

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
    collision: Dict[str, Any] = {}
    kept, surely = bool(ratio <= f), bool(hi / planned <= f)
    if mc.has_obstacles:
        verdict = mc.collision_verdict
        collision = {"collision_probability": float(mc.collision_probability),
                     "collision_fraction": mc.collision_fraction,
                     "collision_interval": mc.collision_interval,
                     "collision_verdict": verdict}
        kept, surely = kept and verdict != "refuted", surely and verdict == "confirmed"
    return PromiseVerdict(
        label=str(label), objective=str(objective), filter=mc.filter.name,
        planned_sum_trace=planned, executed_sum_mse=mc.sum_mse_trace,
        executed_interval=(float(lo), float(hi)), ratio=float(ratio),
        ratio_interval=(float(lo / planned), float(hi / planned)), factor=f,
        kept=kept, kept_surely=surely,
        runs=int(mc.used_runs), seed=int(mc.seed), bootstrap_level=float(mc.bootstrap_level),
        **collision)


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
