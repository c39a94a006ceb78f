"""Memory budget of a solve, estimated before anything is allocated.

:func:`estimate_solve_bytes` returns an upper estimate of the peak memory a call of
:func:`og_planner.core.planning.optimizer.plan` (or
:func:`~og_planner.core.planning.plan_result.evaluate`)
allocates for a problem of horizon ``K``, ``L`` landmarks, state dimension ``n`` and
control dimension ``m``, for an objective and the method ``"auto"`` picks. The planner
node refuses a request whose estimate exceeds its ``max_request_bytes`` before it is
solved, so a request such as K = 10^6 is answered at once instead of ending in
``MemoryError`` (or in the OOM killer) after seconds of allocation.

The model is a sum of terms, each with a coefficient in bytes::

    bytes = BASE + dense[method] * (K m)^2 + K * (c0 + cL * L + cLL * L^2)[objective]

* ``dense`` - the ``(K m) x (K m)`` matrices of single shooting: the exact Hessian and
  the KKT system of the interior point with the dense Newton step (``ipm``: ``lin_aware``,
  and T-LQG with K <= 24; several copies: Hessian, its factor, the goal constraint's
  Hessian) or SLSQP's least-squares workspace (``slsqp``). T-LQG's stage-wise Newton step
  (``stagewise``, :mod:`og_planner.core.planning.stagewise`) forms no dense matrix; its only dense
  part is the SLSQP fallback, which runs only up to
  :data:`~og_planner.core.planning.optimizer.SLSQP_FALLBACK_MAX_VARIABLES` variables. An
  evaluation (``initial``, method ``none``) forms none either (measured: K = 8000 peaks
  at 6.2 MB);
* ``per_step`` - what the forward and adjoint passes keep per step: beliefs,
  linearizations ``H`` (L x n), information matrices, gains; ``lin_aware`` keeps them per
  quadrature point;
* ``obstacles`` - with M > 0 obstacles (issue 18) the chance constraints add
  ``scale * (K m)^2 * (OBSTACLE_DENSE_BYTES + OBSTACLE_BYTES * M)``: every objective then
  takes the dense Newton step (no stage-wise T-LQG), the constraints' Jacobian through the
  covariance recursion (K M x K m) and its propagators (``scale = max(1, n^2 / 4)``).
  Measured (tracemalloc, the door room of ``og_planner/test/test_obstacle_planning.py``,
  3 iterations): T-LQG K = 60 / 120 with M = 3: 3.7 / 14.2 MB, M = 32: 11.4 / 44.4 MB
  (1025 K^2 + 74 K^2 M bytes); lin_aware and OG K = 60, M = 3: 4.7 MB; the unicycle
  (n = 3) K = 60, M = 3: 7.7 MB (2.1 times the single integrator's).

The coefficients were measured with :mod:`tracemalloc` (dense single shooting: T-LQG
K = 200: 21 MB, K = 400: 83 MB; ``og`` K = 200: 15 MB; ``lin_aware`` K = 200: 23 MB,
K = 50 with 30 landmarks: 3.4 MB; stage-wise T-LQG K = 1000: 3.6 MB, K = 3000: 10.8 MB)
and rounded up; ``og_planner/test/test_budget.py`` checks that the estimate bounds the
measured peak on a grid of problems, so a solver change that needs more memory fails
that test.

Pure Python (no rclpy).
"""
from __future__ import annotations

from typing import Dict, Tuple

from og_planner.core.planning.optimizer import SLSQP_FALLBACK_MAX_VARIABLES, STAGEWISE_MIN_HORIZON

__all__ = ["BASE_BYTES", "DENSE_BYTES", "OBSTACLE_BYTES", "OBSTACLE_DENSE_BYTES",
           "PER_STEP_BYTES", "solver_method",
           "estimate_solve_bytes", "format_bytes"]

#: Fixed part: the problem, scratch arrays, the result's copies [bytes].
BASE_BYTES = 8 * 2**20
#: Bytes per ``(K m)^2`` of the dense single-shooting matrices, by method.
DENSE_BYTES: Dict[str, float] = {"ipm": 160.0, "slsqp": 128.0, "stagewise": 128.0,
                                  "none": 0.0}
#: Bytes per step ``(c0, cL, cLL)`` of the per-step arrays (``c0 + cL L + cLL L^2``; the
#: n-dependent part, n <= 3, is in ``c0``), by objective.
PER_STEP_BYTES: Dict[str, Tuple[float, float, float]] = {
    "tlqg": (8192.0, 512.0, 24.0), "og": (8192.0, 512.0, 24.0),
    "sfim": (8192.0, 512.0, 24.0), "initial": (4096.0, 256.0, 16.0),
    "lin_aware": (65536.0, 4096.0, 96.0),
}
#: Bytes per ``scale (K m)^2`` of the obstacle constraints' dense part (module docstring).
OBSTACLE_DENSE_BYTES = 512.0
#: Bytes per ``scale (K m)^2`` and obstacle of the obstacle constraints.
OBSTACLE_BYTES = 32.0
#: Per-step coefficients of an objective not in :data:`PER_STEP_BYTES`.
DEFAULT_PER_STEP_BYTES = PER_STEP_BYTES["lin_aware"]


def solver_method(objective: str, motion_model: str, horizon: int = 0) -> str:
    """Return the method ``optimizer.plan(method="auto")`` picks, as the budget sees it.

    Parameters
    ----------
    objective : str
        ``"tlqg"``, ``"og"``, ``"sfim"``, ``"lin_aware"`` or ``"initial"`` (no solve).
    motion_model : str
    horizon : int, optional
        K: T-LQG takes the stage-wise Newton step above
        :data:`~og_planner.core.planning.optimizer.STAGEWISE_MIN_HORIZON`.

    Returns
    -------
    str
        ``"stagewise"`` (T-LQG on the single integrator, K > 24: the interior point with
        the O(K) Newton step, and the dense SLSQP fallback only up to
        :data:`~og_planner.core.planning.optimizer.SLSQP_FALLBACK_MAX_VARIABLES` variables),
        ``"ipm"`` (T-LQG with K <= 24, ``lin_aware`` and ``mirror_aware`` on the single
        integrator: the
        interior point with the dense Newton step),
        ``"slsqp"`` (everything else) or ``"none"`` (``initial``: an evaluation).
    """
    if objective == "initial":
        return "none"
    if objective == "tlqg" and motion_model == "single_integrator":
        return "stagewise" if horizon > STAGEWISE_MIN_HORIZON else "ipm"
    if objective in ("lin_aware", "mirror_aware") and motion_model == "single_integrator":
        return "ipm"
    return "slsqp"


def estimate_solve_bytes(horizon: int, landmarks: int, objective: str,
                         method: str = "auto", *, state_dim: int = 2, control_dim: int = 2,
                         motion_model: str = "single_integrator", obstacles: int = 0) -> int:
    """Estimate the peak memory of one solve [bytes] (an upper estimate; module docstring).

    Parameters
    ----------
    horizon : int
        K >= 1.
    landmarks : int
        L >= 0.
    objective : str
        The request's objective (``initial`` = an evaluation without optimizing).
    method : {"auto", "ipm", "slsqp", "none"}, optional
        ``auto``: :func:`solver_method` of ``objective`` and ``motion_model``.
    state_dim, control_dim : int, optional
        n and m (2 and 2: the single integrator).
    motion_model : str, optional
        Used by ``method="auto"``.
    obstacles : int, optional
        M >= 0, the problem's obstacles (an evaluation, ``initial``, ignores them: it
        forms no dense matrix).

    Returns
    -------
    int
        Bytes. Computed with Python integers and floats only: no overflow for any size.

    Raises
    ------
    ValueError
        An unknown ``method`` or a negative size.
    """
    if method == "auto":
        method = solver_method(objective, motion_model, int(horizon))
    if method not in DENSE_BYTES:
        raise ValueError(f"method = {method!r}: expected one of {sorted(DENSE_BYTES)} or auto")
    K, L, n, m, M = (int(horizon), int(landmarks), int(state_dim), int(control_dim),
                     int(obstacles))
    if min(K, L, n, m, M) < 0:
        raise ValueError(f"negative size: K = {K}, L = {L}, n = {n}, m = {m}, M = {M}")
    c0, c_l, c_ll = PER_STEP_BYTES.get(objective, DEFAULT_PER_STEP_BYTES)
    scale = max(1.0, (n * n) / 4.0)  # the n-dependent part, measured at n = 2
    dense = float(K * m) ** 2
    if method == "stagewise" and K * m > SLSQP_FALLBACK_MAX_VARIABLES:
        dense = 0.0  # no dense matrix at all: O(K) memory
    total = (BASE_BYTES + DENSE_BYTES[method] * dense
             + float(K) * (c0 * scale + c_l * n / 2.0 * L + c_ll * float(L) ** 2))
    if M and method != "none":
        total += scale * float(K * m) ** 2 * (OBSTACLE_DENSE_BYTES + OBSTACLE_BYTES * M)
    return int(total)


def format_bytes(value: float) -> str:
    """``value`` bytes as a short text (``"1.5 GB"``, decimal units)."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if abs(value) >= size:
            return f"{value / size:.3g} {unit}"
    return f"{int(value)} B"
