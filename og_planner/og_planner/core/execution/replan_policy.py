"""When to replan: :class:`ReplanPolicy` and :class:`ReplanTrigger` (issue 12).

The policy's modes and statistics are described in :mod:`og_planner.core.execution.replanning`
and in ``docs/REPLANNING.md``. No rclpy import here.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass
from typing import Any, Deque, Dict, Optional, Sequence, Tuple

import warnings

import numpy as np

from og_planner.core.estimation.consistency import chi2_band
from og_planner.core.estimation.ekf import UpdateOutcome
from og_planner.core.models.errors import ProblemError

__all__ = ["REPLAN_MODES", "DEPRECATED_REPLAN_MODES", "ON_FAILURE", "ReplanPolicy",
           "ReplanTrigger", "plan_arrays"]

#: Replanning modes: never, every ``period`` steps, on deviation from the plan.
REPLAN_MODES = ("none", "every", "deviation")
#: Old spellings of the modes, still accepted (with a ``DeprecationWarning``) for one release.
DEPRECATED_REPLAN_MODES = {"off": "none"}
#: What a failed replan does: keep executing the old plan, or stop the execution.
ON_FAILURE = ("continue", "abort")

def _is_int(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, np.integer))


@dataclass(frozen=True)
class ReplanPolicy:
    """When to replan and what a failed replan does (see the module docstring).

    Parameters
    ----------
    mode : {"none", "every", "deviation"}
        ``"off"``, the old spelling of ``"none"``, is taken as ``"none"`` with a
        ``DeprecationWarning`` (:data:`DEPRECATED_REPLAN_MODES`).
    period : int
        ``>= 1``; mode ``every`` replans at steps ``period, 2 period, ...``.
    nis_window : int
        ``>= 1`` applied updates in the NIS window (mode ``deviation``).
    nis_probability : float
        In ``(0, 1)``: probability of the two-sided chi-square band of the window's NIS sum.
    sigma_bound : float
        ``> 0`` (``inf`` disables): Mahalanobis distance of ``x_hat - x^p`` under ``P^+``.
    min_remaining : int
        ``>= 1``: no replan when fewer steps remain.
    on_failure : {"continue", "abort"}

    Raises
    ------
    ProblemError
        A field out of range, naming the field (the attribute name).
    """

    mode: str = "none"
    period: int = 10
    nis_window: int = 5
    nis_probability: float = 0.99
    sigma_bound: float = 3.0
    min_remaining: int = 2
    on_failure: str = "continue"

    def __post_init__(self) -> None:
        """Take a deprecated mode spelling as its mode (warning), validate every field."""
        if isinstance(self.mode, str) and self.mode in DEPRECATED_REPLAN_MODES:
            mode = DEPRECATED_REPLAN_MODES[self.mode]
            warnings.warn(f"replan mode {self.mode!r} is deprecated; use {mode!r}",
                          DeprecationWarning, stacklevel=3)
            object.__setattr__(self, "mode", mode)
        self.validate()

    def validate(self) -> "ReplanPolicy":
        """Check every field; return ``self``.

        Raises
        ------
        ProblemError
            Naming the first bad field.
        """
        if self.mode not in REPLAN_MODES:
            raise ProblemError.for_field("mode", self.mode, f"must be one of {REPLAN_MODES}")
        for name in ("period", "nis_window", "min_remaining"):
            v = getattr(self, name)
            if not _is_int(v) or v < 1:
                raise ProblemError.for_field(name, v, "must be an integer >= 1")
        q = self.nis_probability
        if isinstance(q, bool) or not isinstance(q, (int, float)) or not 0.0 < float(q) < 1.0:
            raise ProblemError.for_field("nis_probability", q, "must be in (0, 1)")
        s = self.sigma_bound
        if isinstance(s, bool) or not isinstance(s, (int, float)) or np.isnan(s) or not s > 0:
            raise ProblemError.for_field("sigma_bound", s, "must be > 0 (inf disables it)")
        if self.on_failure not in ON_FAILURE:
            raise ProblemError.for_field("on_failure", self.on_failure,
                                         f"must be one of {ON_FAILURE}")
        return self

    def to_dict(self) -> Dict[str, Any]:
        """Plain fields (JSON-able; an infinite ``sigma_bound`` as ``None``)."""
        d = asdict(self)
        if not np.isfinite(d["sigma_bound"]):
            d["sigma_bound"] = None
        return d


def plan_arrays(states: Any, P: Any) -> Tuple[np.ndarray, np.ndarray]:
    """Check a plan's means ``(K + 1, n)`` and covariances ``(K + 1, n, n)``; return arrays."""
    X = np.asarray(states, dtype=float)
    C = np.asarray(P, dtype=float)
    if X.ndim != 2 or X.shape[0] < 2:
        raise ProblemError.for_field("plan_states", X.shape, "need (K + 1 >= 2, n_x)")
    n = X.shape[1]
    if C.shape != (X.shape[0], n, n):
        raise ProblemError.for_field("plan_P", C.shape, f"need ({X.shape[0]}, {n}, {n})")
    return X, C


class ReplanTrigger:
    """Decides, after each update, whether to replan (the policy of :class:`ReplanPolicy`).

    Parameters
    ----------
    policy : ReplanPolicy
    plan_states : array_like, shape (K' + 1, n_x)
        The current plan's means; row ``i`` is step ``start_step + i``.
    plan_P : array_like, shape (K' + 1, n_x, n_x)
        Its planned covariances.
    start_step : int, optional
        The execution step of the plan's row 0.
    """

    def __init__(self, policy: ReplanPolicy, plan_states: Any, plan_P: Any,
                 start_step: int = 0) -> None:
        self.policy = policy.validate()
        self._window: Deque[Tuple[float, int]] = deque(maxlen=int(policy.nis_window))
        self.reset(plan_states, plan_P, start_step)

    def reset(self, plan_states: Any, plan_P: Any, start_step: int) -> None:
        """Follow a new plan from ``start_step`` on; the NIS window starts afresh."""
        self.states, self.P = plan_arrays(plan_states, plan_P)
        self.start_step = int(start_step)
        self.end_step = self.start_step + self.states.shape[0] - 1
        self._window.clear()

    def clear_window(self) -> None:
        """Forget the NIS of the window (after a failed replan)."""
        self._window.clear()

    @property
    def window_nis(self) -> Tuple[float, int]:
        """``(sum NIS, degrees of freedom)`` of the current window."""
        return (float(sum(v for v, _ in self._window)), int(sum(d for _, d in self._window)))

    def deviation(self, step: int, x_hat: Sequence[float]) -> float:
        """Mahalanobis distance of ``x_hat - x^p_step`` under ``P^+_step`` (NaN if singular)."""
        i = int(step) - self.start_step
        if not 0 <= i < self.states.shape[0]:
            raise ProblemError.for_field("step", step, f"outside the plan's steps "
                                         f"{self.start_step}..{self.end_step}")
        e = np.asarray(x_hat, dtype=float) - self.states[i]
        try:
            d2 = float(e @ np.linalg.solve(self.P[i], e))
        except np.linalg.LinAlgError:
            return float("nan")
        return float(np.sqrt(max(d2, 0.0)))

    def observe(self, step: int, outcome: Optional[UpdateOutcome], x_hat: Sequence[float]
                ) -> Optional[str]:
        """Record the update that brought the belief to ``step``; return a reason to replan.

        Parameters
        ----------
        step : int
            The belief's step after the update (``t + 1`` for the update of step ``t``).
        outcome : UpdateOutcome or None
            The update (its NIS counts when it was applied).
        x_hat : array_like, shape (n_x,)
            The estimate after the update.

        Returns
        -------
        str or None
            Why to replan now, or None.
        """
        p = self.policy
        if outcome is not None and outcome.applied and outcome.dim > 0 \
                and np.isfinite(outcome.nis):
            self._window.append((float(outcome.nis), int(outcome.dim)))
        remaining = self.end_step - int(step)
        if p.mode == "none" or remaining < p.min_remaining:
            return None
        if p.mode == "every":
            return f"every {p.period} steps" if int(step) % p.period == 0 else None
        if len(self._window) == p.nis_window:
            total, dof = self.window_nis
            lo, hi = chi2_band(p.nis_probability, dof)
            if not lo <= total <= hi:
                return (f"NIS of the last {p.nis_window} updates {total:.4g} outside its "
                        f"{100 * p.nis_probability:g}% band [{lo:.4g}, {hi:.4g}] ({dof} dof)")
        if np.isfinite(p.sigma_bound):
            d = self.deviation(step, x_hat)
            if np.isfinite(d) and d > p.sigma_bound:
                return (f"estimate {d:.3g} sigma from the plan (bound {p.sigma_bound:g} sigma "
                        f"of the planned P)")
        return None
