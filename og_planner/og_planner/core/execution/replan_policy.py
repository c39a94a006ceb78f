"""When to replan: :class:`ReplanPolicy` and :class:`ReplanTrigger` (issue 12).

The policy's modes and statistics are described in :mod:`og_planner.core.execution.replanning`
and in ``docs/REPLANNING.md``. No rclpy import here.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Dict, Optional, Tuple

import warnings

import numpy as np

from og_planner.core.estimation.consistency import NISWindow, chi2_bands
from og_planner.core.models.errors import ProblemError

__all__ = ["REPLAN_MODES", "DEPRECATED_REPLAN_MODES", "ON_FAILURE", "ACCEPT", "ACCEPT_COSTS",
           "ReplanPolicy",
           "ReplanTrigger", "plan_arrays"]

#: Replanning modes: never, every ``period`` steps, on deviation from the plan.
REPLAN_MODES = ("none", "every", "deviation")
#: Old spellings of the modes, still accepted (with a ``DeprecationWarning``) for one release.
DEPRECATED_REPLAN_MODES = {"off": "none"}
#: What a failed replan does: keep executing the old plan, or stop the execution.
ON_FAILURE = ("continue", "abort")
#: Which successful replans the execution follows: only one whose predicted remaining cost
#: is lower than continuing the current plan's (``better``, issue 22), or every one
#: (``always``, the behaviour before issue 22).
ACCEPT = ("better", "always")
#: What ``accept = "better"`` compares: the predicted estimation error (``lin_aware``'s own
#: objective for its plans, the T-LQG cost for the others), the plan's own objective,
#: or every plan by ``lin_aware``'s linearization-aware prediction
#: (:func:`~og_planner.core.execution.replanning.acceptance_objective`).
ACCEPT_COSTS = ("estimation", "objective", "lin_aware")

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
    accept : {"better", "always"}
        ``better`` (default): a new plan is followed only when its predicted remaining cost
        (the plan's objective from the current belief) is lower than that of continuing the
        current plan from the same belief; otherwise the replan is *rejected* (not a failure:
        the execution continues on its plan, whatever ``on_failure`` says). ``always``:
        every successful replan is followed (``docs/REPLANNING.md``).
    accept_cost : {"estimation", "objective", "lin_aware"}
        The predicted cost ``better`` compares (:data:`ACCEPT_COSTS`; default
        ``estimation``; ``lin_aware``: the linearization-aware cost of eqs. LA-1..LA-7 for
        every plan).
    relax_goal : bool
        ``True`` (default): when the goal ball cannot be reached from the estimate in the
        remaining steps, the replan's goal ball is grown to the nearest reachable distance
        plus ``r_g`` instead of the request being refused
        (:func:`~og_planner.core.execution.replanning.make_replan_request`).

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
    accept: str = "better"
    accept_cost: str = "estimation"
    relax_goal: bool = True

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
        if self.accept not in ACCEPT:
            raise ProblemError.for_field("accept", self.accept, f"must be one of {ACCEPT}")
        if self.accept_cost not in ACCEPT_COSTS:
            raise ProblemError.for_field("accept_cost", self.accept_cost,
                                         f"must be one of {ACCEPT_COSTS}")
        if not isinstance(self.relax_goal, (bool, np.bool_)):
            raise ProblemError.for_field("relax_goal", self.relax_goal, "must be a boolean")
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
    """Decides, after each update, which of N runs replan (the policy of :class:`ReplanPolicy`).

    Parameters
    ----------
    policy : ReplanPolicy
    runs : int, optional
        ``N`` (default 1: the tracker's execution).
    """

    def __init__(self, policy: ReplanPolicy, runs: int = 1) -> None:
        self.policy = policy.validate()
        self.window = NISWindow(int(runs), int(policy.nis_window))

    def clear_window(self, runs: np.ndarray) -> None:
        """Forget the NIS windows of runs ``runs`` (after their replan, failed or not)."""
        self.window.clear(np.asarray(runs, dtype=int))

    def window_nis_of(self, run: int = 0) -> Tuple[float, int]:
        """``(sum NIS, degrees of freedom)`` of run ``run``'s window."""
        total, dof = self.window.sums(np.array([int(run)]))
        return float(total[0]), int(dof[0])

    @staticmethod
    def deviation(x_hat: np.ndarray, plan_x: np.ndarray, plan_P: np.ndarray) -> np.ndarray:
        """Mahalanobis distance of ``x_hat - x^p`` under ``P^+`` per run (NaN if singular)."""
        e = np.asarray(x_hat, dtype=float) - np.asarray(plan_x, dtype=float)
        d2 = np.full(e.shape[0], np.nan)
        C = np.asarray(plan_P, dtype=float)
        ok = np.all(np.isfinite(C), axis=(1, 2)) & (np.abs(np.linalg.det(C)) > 0)
        if ok.any():
            d2[ok] = np.einsum("ri,ri->r", e[ok], np.linalg.solve(C[ok], e[ok][..., None])[..., 0])
        return np.sqrt(np.maximum(d2, 0.0))

    def observe(self, step: int, outcome: Any, x_hat: np.ndarray, plan_x: np.ndarray,
                plan_P: np.ndarray, end_step: int, active: Optional[np.ndarray] = None
                ) -> Dict[int, str]:
        """Record the update that brought the beliefs to ``step``; return the runs to replan.

        Parameters
        ----------
        step : int
            The beliefs' step after the update (``t + 1`` for the update of step ``t``).
        outcome : BatchOutcome or UpdateOutcome
            The update (a run's NIS counts where it was applied; an ``UpdateOutcome`` for a
            trigger of one run).
        x_hat : ndarray, shape (N, n_x)
            The estimates after the update.
        plan_x, plan_P : ndarray, shape (N, n_x), (N, n_x, n_x)
            Each run's planned mean and covariance at ``step``.
        end_step : int
            The last step of the plans (``K``).
        active : ndarray of bool, shape (N,), optional
            Runs that may replan (default all).

        Returns
        -------
        dict
            ``{run: reason}`` of the runs to replan now.
        """
        p = self.policy
        nis = np.atleast_1d(np.asarray(outcome.nis, dtype=float))
        dim = np.atleast_1d(np.asarray(outcome.dim, dtype=int))
        use = np.atleast_1d(np.asarray(outcome.applied, dtype=bool)) & (dim > 0) \
            & np.isfinite(nis)
        r = np.flatnonzero(use)
        if r.size:
            self.window.push(r, nis[r], dim[r])
        remaining = int(end_step) - int(step)
        if p.mode == "none" or remaining < p.min_remaining:
            return {}
        N = nis.size
        act = np.ones(N, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        if p.mode == "every":
            if int(step) % p.period:
                return {}
            return {int(k): f"every {p.period} steps" for k in np.flatnonzero(act)}
        reasons: Dict[int, str] = {}
        full = np.flatnonzero(act & (self.window.count >= p.nis_window))
        if full.size:
            total, dof = self.window.sums(full)
            lo, hi = chi2_bands(p.nis_probability, dof)
            for k in np.flatnonzero(~((lo <= total) & (total <= hi))):
                reasons[int(full[k])] = (
                    f"NIS of the last {p.nis_window} updates {total[k]:.4g} outside its "
                    f"{100 * p.nis_probability:g}% band [{lo[k]:.4g}, {hi[k]:.4g}] "
                    f"({int(dof[k])} dof)")
        if np.isfinite(p.sigma_bound):
            rest = np.flatnonzero(act & ~np.isin(np.arange(N), list(reasons)))
            if rest.size:
                d = self.deviation(np.asarray(x_hat)[rest], np.asarray(plan_x)[rest],
                                   np.asarray(plan_P)[rest])
                for k in np.flatnonzero(np.isfinite(d) & (d > p.sigma_bound)):
                    reasons[int(rest[k])] = (
                        f"estimate {d[k]:.3g} sigma from the plan (bound {p.sigma_bound:g} "
                        f"sigma of the planned P)")
        return dict(sorted(reasons.items()))
