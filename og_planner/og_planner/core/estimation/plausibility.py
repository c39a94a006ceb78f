"""Physical plausibility of measurements, checked before they reach the filter.

A measurement value that no robot can produce is rejected before the EKF sees it (the
Mahalanobis gate of :class:`~og_planner.core.estimation.ekf.BeliefEKF` then judges the plausible
ones against the predicted belief). For the observation models of
:mod:`og_planner.core.models.observation_model`:

* any model: the value is finite (reason ``non-finite``);
* ``range``: ``0 <= r <= max_range`` (``negative range``, ``beyond max_range``);
* ``range_squared`` (``h = 0.5 ||x - l||^2``): ``0 <= h <= 0.5 max_range^2``
  (``negative range_squared``, ``beyond max_range``);
* ``bearing``: ``-pi <= b <= pi`` (``bearing outside [-pi, pi]``).

Each value is checked by its own kind: a ``range_bearing`` measurement names the kind of
each value (``kinds``, ``RangeMeasurement.kinds``; the model's ``row_kinds`` of the rows
measured), a single-kind model's values are all of its kind. The measurement models of this
project add Gaussian noise to these values (the simulated sensor does not clip them; it wraps
its bearings to ``[-pi, pi)``, a sensor that does not is still plausible), so a value just
outside its physical range is what the sensor model produces near a landmark (a range² of
-0.09 with ``sigma_nu = 0.1``) or near ``+-pi``. With the noise's standard deviations
``sigma_i`` given, a value is impossible only beyond ``n_sigma sigma_i`` (default
:data:`DEFAULT_N_SIGMA` = 5: a value of the model is rejected with probability below 3e-7)
outside its range; without them the bounds are exact.

:func:`implausible` lists every impossible value with its reason; :func:`reason_kind`
maps a reason to its kind (one of :data:`KINDS`), the key under which the tracker counts
rejections in ``/diagnostics``. No rclpy import (numpy only).
"""

from __future__ import annotations

import math
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.models.errors import ProblemError

__all__ = ["DEFAULT_N_SIGMA", "KINDS", "implausible", "implausible_runs", "implausible_reason",
           "reason_kind", "check_max_range"]

#: Noise standard deviations a value may lie outside its physical range (module docstring).
DEFAULT_N_SIGMA = 5.0

#: The kinds of physically impossible values (the rejection counters' keys).
KINDS = ("non-finite", "negative range", "negative range_squared", "beyond max_range",
         "bearing outside [-pi, pi]")


def check_max_range(max_range: float, field: str = "max_range", allow_inf: bool = False
                    ) -> float:
    """Validate ``max_range``: a finite number ``> 0`` [m] (``allow_inf``: or ``inf``, no bound).

    Raises
    ------
    ProblemError
        Naming ``field``.
    """
    if isinstance(max_range, bool) or not isinstance(max_range, (int, float, np.floating)):
        raise ProblemError.for_field(field, max_range, "need a finite number > 0 [m]")
    value = float(max_range)
    if math.isnan(value) or value <= 0.0 or (math.isinf(value) and not allow_inf):
        raise ProblemError.for_field(field, max_range, "must be finite and > 0 [m]")
    return float(max_range)


def _violations(model: str, z: np.ndarray, max_range: float, tol: np.ndarray,
                kinds: Optional[Any] = None) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(non-finite, below, above)`` masks of values ``z`` (..., d) of ``model``.

    ``kinds`` (d,): each value's kind (None: every value is of ``model``'s kind).
    """
    bad = ~np.isfinite(z)
    zf = np.where(bad, 0.0, z)
    kind = np.full(z.shape[-1:] if z.ndim else (), model, dtype=object) if kinds is None \
        else np.asarray(kinds, dtype=object).reshape(-1)
    lo = np.full(kind.shape, -np.inf)
    hi = np.full(kind.shape, np.inf)
    rng, sq, brg = kind == "range", kind == "range_squared", kind == "bearing"
    lo[rng | sq] = 0.0
    hi[rng] = max_range
    hi[sq] = 0.5 * max_range * max_range
    lo[brg], hi[brg] = -math.pi, math.pi
    return bad, ~bad & (zf < lo - tol), ~bad & (zf > hi + tol)


def _tolerance(z: np.ndarray, sigmas: Optional[Any], n_sigma: float) -> np.ndarray:
    if sigmas is None:
        return np.zeros(z.shape)
    s = np.asarray(sigmas, dtype=float)
    if s.shape != z.shape:
        s = s.reshape(-1)
        if s.size != z.size:
            return np.zeros(z.shape)
        s = s.reshape(z.shape)
    return float(n_sigma) * np.where(np.isfinite(s) & (s > 0.0), s, 0.0)


def _kinds(model: str, kinds: Optional[Sequence[str]], n: int) -> Optional[np.ndarray]:
    """Each value's kind, or None (all of ``model``'s); wrong lengths: ``model``'s."""
    if kinds is None or len(kinds) == 0:
        return None
    k = np.asarray(kinds, dtype=object).reshape(-1)
    return k if k.size == n else None


def implausible(model: str, values: Sequence[float], max_range: float,
                sigmas: Optional[Sequence[float]] = None, n_sigma: float = DEFAULT_N_SIGMA,
                kinds: Optional[Sequence[str]] = None) -> List[Tuple[int, str]]:
    """Index and reason of every physically impossible value of a measurement.

    Parameters
    ----------
    model : str
        ``"range"``, ``"range_squared"``, ``"bearing"`` or ``"range_bearing"`` (another
        model, or ``range_bearing`` without ``kinds``: only the finiteness is checked).
    values : sequence of float
        The measured values.
    max_range : float
        The sensor's largest range [m] (> 0; ``inf``: no bound; :func:`check_max_range`).
    sigmas : sequence of float, optional
        Standard deviation of each value's noise (the model's ``sqrt(R_ii)``); ``None``:
        exact bounds.
    n_sigma : float, optional
        Tolerance outside the physical range, in ``sigmas`` (module docstring).
    kinds : sequence of str, optional
        The kind of each value (``"range"``, ``"range_squared"``, ``"bearing"``); None or
        empty: every value is of ``model``'s kind.

    Returns
    -------
    list of (int, str)
        ``(index, reason)``, reasons such as ``"non-finite"``, ``"negative range"``,
        ``"negative range_squared"``, ``"beyond max_range 50 m"`` or
        ``"bearing outside [-pi, pi]"`` (:func:`reason_kind` gives the kind); empty when
        every value is possible.
    """
    max_range = check_max_range(max_range, allow_inf=True)
    z = np.asarray(values, dtype=float).reshape(-1)
    kind = _kinds(model, kinds, z.size)
    nonfinite, below, above = _violations(model, z, max_range, _tolerance(z, sigmas, n_sigma),
                                          kind)
    out: List[Tuple[int, str]] = []
    for i in np.flatnonzero(nonfinite | below | above).tolist():
        k = model if kind is None else str(kind[i])
        if nonfinite[i]:
            out.append((i, "non-finite"))
        elif k == "bearing":
            out.append((i, "bearing outside [-pi, pi]"))
        elif below[i]:
            out.append((i, f"negative {k}"))
        elif k == "range":
            out.append((i, f"beyond max_range {max_range:g} m"))
        else:
            out.append((i, f"beyond max_range {max_range:g} m (0.5 r^2 > "
                           f"{0.5 * max_range * max_range:g} m^2)"))
    return out


def implausible_runs(model: str, values: np.ndarray, max_range: float = math.inf,
                     sigmas: Optional[np.ndarray] = None, n_sigma: float = DEFAULT_N_SIGMA,
                     kinds: Optional[Sequence[str]] = None) -> np.ndarray:
    """Per run: does its measurement hold a value :func:`implausible` refuses? shape ``(N,)``.

    Parameters
    ----------
    model : str
    values : ndarray, shape (N, d)
        One measurement per run.
    max_range : float, optional
        Default ``inf`` (no bound).
    sigmas : ndarray, shape (N, d), optional
    n_sigma : float, optional
    kinds : sequence of str, shape (d,), optional
        The kind of each column (the runs share their rows).
    """
    max_range = check_max_range(max_range, allow_inf=True)
    z = np.asarray(values, dtype=float)
    kind = _kinds(model, kinds, z.shape[-1])
    nonfinite, below, above = _violations(model, z, max_range, _tolerance(z, sigmas, n_sigma),
                                          kind)
    return np.any(nonfinite | below | above, axis=-1)


def implausible_reason(model: str, landmark_ids: Sequence[int], values: Sequence[float],
                       max_range: float, sigmas: Optional[Sequence[float]] = None,
                       n_sigma: float = DEFAULT_N_SIGMA,
                       kinds: Optional[Sequence[str]] = None) -> str:
    """One line naming the impossible values of a measurement (``""``: none).

    E.g. ``"values: landmark 2: negative range_squared (-5)"``; at most three values are
    quoted, the rest are counted. ``kinds`` as in :func:`implausible`.
    """
    bad = implausible(model, values, max_range, sigmas, n_sigma, kinds)
    if not bad:
        return ""
    ids = list(np.asarray(landmark_ids).reshape(-1).tolist())
    z = np.asarray(values, dtype=float).reshape(-1)
    parts = [f"landmark {ids[i] if i < len(ids) else i}: {why} ({z[i]:.6g})"
             for i, why in bad[:3]]
    more = f" and {len(bad) - 3} more" if len(bad) > 3 else ""
    return "values: physically impossible: " + "; ".join(parts) + more


def reason_kind(reason: str) -> str:
    """Return the kind (:data:`KINDS`) of a reason of :func:`implausible`.

    Raises
    ------
    ValueError
        ``reason`` is not one :func:`implausible` gives.
    """
    for kind in sorted(KINDS, key=len, reverse=True):  # "negative range_squared" first
        if reason.startswith(kind):
            return kind
    raise ValueError(f"not a plausibility reason: {reason!r}")
