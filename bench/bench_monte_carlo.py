#!/usr/bin/env python3
r"""Monte Carlo at the speed of numpy (issue 21): our ``monte_carlo`` against a batched numpy loop.

What is timed
-------------
*Ours*: the whole call ``monte_carlo(problem, states, controls, planned_P,
MonteCarloSettings(runs=N, seed=s, execution=ExecutionSettings(filter=...)))``
(:mod:`og_planner.core.evaluation.monte_carlo`, its defaults otherwise: 1000 bootstrap
resamples, verdicts, percentiles), median wall time over ``--repeats``.

*The baseline* (:func:`baseline_monte_carlo`, in this file): the same closed loop written as
plain vectorized numpy over all N runs at once (arrays with a leading run axis), no
og_planner filter or loop class (og_planner gives only the problem, the plan and the LQR
gains :func:`~og_planner.core.planning.feedback.lqr_gains` with the tracker's default
weights). For the single integrator and the range-squared sensor, per step ``t``::

    u     = clip_{||u|| <= r_u}(u^p_t - L_t (x_hat - x^p_t))
    x     = x + u + w_t                                   w_t ~ N(0, Sigma_w)
    z     = h(x) + sqrt(R_ii(x)) nu_t,  h_i = 1/2 ||p - l_i||^2,  R_ii = sigma_nu + c r_i^2
    x^-   = x_hat + u,   P^- = P + Sigma_w                EKF predict
    EKF:  H, R at x^-; K = P^- H^T (H P^- H^T + R)^{-1}; x_hat = x^- + K (z - h(x^-));
          P = (I - K H) P^- (I - K H)^T + K R K^T          (Joseph form, then symmetrized)
    IEKF: 10 Gauss-Newton steps x_{i+1} = x^- + K_i (z - h(x_i) - H_i (x^- - x_i)),
          H_i = H(x_i), R at x^-; Joseph form with the last K_i, H_i
    SLR:  the 3 x 3 Gauss-Hermite statistical linearization over N(x^-, P^-) (as
          ``filters.slr_update``: Hbar = M L^{-1}, R + Omega, Joseph form)

from the prior ``(x^p_0, P^+_0)`` (the plan's), with the statistics ``tr MSE_t`` and the
mean NEES per step. Two noise modes, both timed:

(a) *plain*: one generator for all runs, ``default_rng(seed).standard_normal((N, D))``,
    ``D = n_x + K (n_w + L)``: the fastest honest numpy loop;
(b) *per-run streams*: run ``i`` draws ``default_rng(seed + i).standard_normal(D)``, which
    are the numbers of our :class:`~og_planner.core.execution.simulation.RobotSimulator`
    (``x_0``, then per step ``w_t`` and ``nu``; Gaussian vectors transformed as
    ``Generator.multivariate_normal(method='eigh')`` does: ``mean + g @ (U sqrt|s|)^T``).
    So (b) computes our numbers: its ``sum_t tr MSE_t`` must equal ours to 1e-9 (relative),
    and the check is printed (``og_planner/test/test_bench_monte_carlo.py`` checks it per
    step).

The targets (of issue 21) are judged against (b), which draws what ours must draw; the
ratio to (a) is printed beside it.

Sections
--------
1. The range-squared T-LQG plan (``paper_range_squared``, K = 7), ``--runs`` (2000) runs,
   the filters ``ekf``, ``iekf`` (ours: ``check_filter('iekf', max_iterations=10)``: at
   most 10 iterations, stopping at its tolerance; the baseline always does 10) and
   ``slr``: ours, (a), (b), the ratios, the targets met or not, ``sum tr MSE`` of each and
   the check (b) = ours.
2. Cost per run-step of ours vs N (``--n-list``, K = 7, EKF), with (b) beside it.
3. Cost per run-step vs K (``--k-list``) at N = ``--k-runs`` (EKF): straight-line plans
   (``paper_range_squared`` with ``horizon = K``, ``r_u = 0.8``, the initial path evaluated).
4. Peak memory of ours (and of (b)) for N = ``--memory-runs`` (100,000) at K = 7 (EKF),
   each in a fresh child process: the growth of the peak RSS (``ru_maxrss``) over one call,
   and the peak traced by ``tracemalloc`` over a second call (target < 1 GB).

Run::

    python bench/bench_monte_carlo.py            # full (with the batched monte_carlo: minutes)
    python bench/bench_monte_carlo.py --quick    # 2 repeats, no N = 100,000, no memory
    # against the per-run loop (≈ 6 ms per run and filter), keep N small:
    python bench/bench_monte_carlo.py --quick --runs 200 --n-list 100,200 \
        --k-list 7,100 --k-runs 100
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import resource
import statistics
import subprocess
import sys
import time
import tracemalloc
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add noise

import numpy as np

_SRC = pathlib.Path(__file__).resolve().parents[1] / "og_planner"
if _SRC.is_dir() and str(_SRC) not in sys.path:
    sys.path.insert(0, str(_SRC))

from og_planner.core.estimation.filters import check_filter  # noqa: E402
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo  # noqa: E402
from og_planner.core.execution.run import ExecutionSettings  # noqa: E402
from og_planner.core.models.problem import PlanningProblem, straight_line_controls  # noqa: E402
from og_planner.core.models.scenarios import load_scenario  # noqa: E402
from og_planner.core.planning.feedback import (  # noqa: E402
    DEFAULT_LQR_CONTROL_WEIGHT,
    DEFAULT_LQR_STATE_WEIGHT,
    lqr_gains,
    resolve_weight,
)
from og_planner.core.planning.optimizer import PlanSettings, plan  # noqa: E402
from og_planner.core.planning.plan_result import evaluate  # noqa: E402

#: The baseline's filters (the names of ``ExecutionSettings.filter``).
BASELINE_FILTERS = ("ekf", "iekf", "slr")
#: Noise modes of the baseline: one generator, or run i's own ``default_rng(seed + i)``.
NOISE_MODES = ("plain", "streams")
#: Gauss-Newton iterations of the baseline's IEKF (and the cap given to ours).
IEKF_ITERATIONS = 10
#: Relative tolerance of the check "baseline (b) = ours".
CHECK_RTOL = 1e-9
#: Issue 21's targets per filter: (max ratio ours / baseline (b) or None, max seconds).
TARGETS: Dict[str, Tuple[Optional[float], float]] = {
    "ekf": (2.5, 0.2), "iekf": (2.0, 0.6), "slr": (None, 0.6)}
#: Issue 21's memory target for N = 100,000 at K = 7 [bytes].
MEMORY_TARGET = 1 << 30


# ----------------------------------------------------------------------------- the baseline
@dataclass
class BaselineResult:
    """What :func:`baseline_monte_carlo` returns (all N runs, none left out).

    Attributes
    ----------
    true_states, estimates : ndarray, shape (N, K + 1, n_x)
    covariances : ndarray, shape (N, K + 1, n_x, n_x)
    mse_trace : ndarray, shape (K + 1,)
        ``tr mean_i e e^T`` with ``e = x - x_hat``.
    mean_nees : ndarray, shape (K + 1,)
        ``mean_i e^T P^{-1} e``.
    """

    true_states: np.ndarray
    estimates: np.ndarray
    covariances: np.ndarray
    mse_trace: np.ndarray
    mean_nees: np.ndarray

    @property
    def sum_mse_trace(self) -> float:
        """``sum_{t=1}^K tr MSE_t`` (as ``MonteCarloResult.sum_mse_trace``)."""
        return float(self.mse_trace[1:].sum())


def _eigh_factor(cov: np.ndarray) -> np.ndarray:
    """``U sqrt|s|`` of ``cov = U diag(s) U^T``: numpy's ``multivariate_normal(method='eigh')``."""
    s, u = np.linalg.eigh(cov)
    return u * np.sqrt(np.abs(s))


def _gauss_hermite() -> Tuple[np.ndarray, np.ndarray]:
    """Return the 3 x 3 Gauss-Hermite product rule: nodes (9, 2) ``0, +-sqrt 3``, weights (9,)."""
    s3 = np.sqrt(3.0)
    nodes, wts = np.array([-s3, 0.0, s3]), np.array([1.0, 4.0, 1.0]) / 6.0
    a, b = np.meshgrid(nodes, nodes, indexing="ij")
    wa, wb = np.meshgrid(wts, wts, indexing="ij")
    return np.c_[a.ravel(), b.ravel()], (wa * wb).ravel()


def standard_draws(runs: int, dim: int, seed: int, noise: str) -> np.ndarray:
    """Draw standard normals ``(runs, dim)``: one generator (``plain``) or one per run.

    With ``streams`` row ``i`` is ``default_rng(seed + i).standard_normal(dim)``: the
    numbers the simulator reset with ``seed + i`` draws, in its order (a Generator's
    normals do not depend on how the draws are split into calls).
    """
    if noise == "plain":
        return np.random.default_rng(seed).standard_normal((runs, dim))
    if noise != "streams":
        raise ValueError(f"noise must be one of {NOISE_MODES}, not {noise!r}")
    out = np.empty((runs, dim))
    for i in range(runs):
        np.random.default_rng(seed + i).standard_normal(out=out[i])
    return out


def _mT(a: np.ndarray) -> np.ndarray:
    return np.swapaxes(a, -1, -2)


def baseline_monte_carlo(problem: PlanningProblem, states: Any, controls: Any, planned_P: Any,
                         runs: int, *, seed: int = 0, filter: str = "ekf",
                         noise: str = "streams", iterations: int = IEKF_ITERATIONS
                         ) -> BaselineResult:
    """Run the closed loop of N runs as batched numpy (the module docstring gives the math).

    Parameters
    ----------
    problem : PlanningProblem
        A single integrator with a range-squared sensor (what the baseline implements).
    states, controls, planned_P : array_like
        The plan ``x^p`` (K + 1, n), ``u^p`` (K, n), ``P^+`` (K + 1, n, n); ``planned_P[0]``
        is the prior covariance.
    runs : int
        ``N``.
    seed : int, optional
        ``plain``: the one generator's seed; ``streams``: run ``i`` uses ``seed + i``.
    filter : {"ekf", "iekf", "slr"}, optional
    noise : {"plain", "streams"}, optional
    iterations : int, optional
        The IEKF's Gauss-Newton steps (always all of them).

    Returns
    -------
    BaselineResult
    """
    if problem.motion_model != "single_integrator" or problem.observation_model != "range_squared":
        raise ValueError("the baseline is the single integrator with a range-squared sensor")
    if filter not in BASELINE_FILTERS:
        raise ValueError(f"filter must be one of {BASELINE_FILTERS}, not {filter!r}")
    Xp = np.asarray(states, dtype=float)
    Up = np.asarray(controls, dtype=float)
    P0 = np.asarray(planned_P, dtype=float)[0]
    K, n = Up.shape[0], Xp.shape[1]
    N = int(runs)
    lm = np.asarray(problem.landmarks, dtype=float)
    L = lm.shape[0]
    sigma, c, r_u = problem.measurement_noise, problem.distance_coeff, problem.control_bound
    Sw = np.asarray(problem.process_noise, dtype=float)
    n_w = Sw.shape[0]
    eye = np.eye(n)
    gains = np.array(lqr_gains([eye] * K, [eye] * K,  # A_t = B_t = I
                               resolve_weight(DEFAULT_LQR_STATE_WEIGHT, n, "lqr_state_weight"),
                               resolve_weight(DEFAULT_LQR_CONTROL_WEIGHT, n,
                                              "lqr_control_weight")))

    g = standard_draws(N, n + K * (n_w + L), seed, noise)
    x = problem.start_mean + g[:, :n] @ _eigh_factor(problem.initial_covariance).T
    per_step = g[:, n:].reshape(N, K, n_w + L)
    W = per_step[..., :n_w] @ _eigh_factor(Sw).T  # (N, K, n): G = I
    NU = per_step[..., n_w:]                      # (N, K, L)

    def model(xs: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``h`` (N, L), ``H`` (N, L, n) and the diagonal of ``R`` (N, L) at ``xs``."""
        d = xs[:, None, :2] - lm
        r2 = np.einsum("rli,rli->rl", d, d)
        H = np.zeros((xs.shape[0], L, n))
        H[..., :2] = d
        return 0.5 * r2, H, sigma + c * r2

    def gain(Pm: np.ndarray, H: np.ndarray, Rm: np.ndarray) -> np.ndarray:
        PHT = Pm @ _mT(H)
        return PHT @ np.linalg.inv(H @ PHT + Rm)

    def joseph(Pm: np.ndarray, Kg: np.ndarray, H: np.ndarray, Rm: np.ndarray) -> np.ndarray:
        IKH = eye - Kg @ H
        P = IKH @ Pm @ _mT(IKH) + Kg @ Rm @ _mT(Kg)
        return 0.5 * (P + _mT(P))

    def mv(A: np.ndarray, v: np.ndarray) -> np.ndarray:
        return (A @ v[..., None])[..., 0]

    xi, wq = _gauss_hermite()

    def update(xm: np.ndarray, Pm: np.ndarray, z: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        hx, H, Rd = model(xm)
        Rm = Rd[..., None] * np.eye(L)
        if filter == "ekf":
            Kg = gain(Pm, H, Rm)
            return xm + mv(Kg, z - hx), joseph(Pm, Kg, H, Rm)
        if filter == "iekf":
            x_i = xm
            for _ in range(int(iterations)):
                hx, H, _ = model(x_i)
                Kg = gain(Pm, H, Rm)
                x_i = xm + mv(Kg, z - hx - mv(H, xm - x_i))
            return x_i, joseph(Pm, Kg, H, Rm)
        Lc = np.linalg.cholesky(Pm[:, :2, :2])                  # (N, 2, 2)
        nodes = xm[:, None, :2] + xi @ _mT(Lc)                  # (N, J, 2)
        d = nodes[:, :, None, :] - lm                           # (N, J, L, 2)
        y = 0.5 * np.einsum("rjli,rjli->rjl", d, d)             # (N, J, L)
        ybar = np.einsum("j,rjl->rl", wq, y)
        M = _mT(y) @ (wq[:, None] * xi)                         # (N, L, 2)
        Dy = y - ybar[:, None, :]
        Om = _mT(wq[:, None] * Dy) @ Dy - M @ _mT(M)
        Hb = np.zeros((xm.shape[0], L, n))
        Hb[..., :2] = M @ np.linalg.inv(Lc)
        Re = Rm + 0.5 * (Om + _mT(Om))
        Kg = gain(Pm, Hb, Re)
        return xm + mv(Kg, z - ybar), joseph(Pm, Kg, Hb, Re)

    true_states = np.empty((N, K + 1, n))
    estimates = np.empty((N, K + 1, n))
    covariances = np.empty((N, K + 1, n, n))
    xh = np.repeat(Xp[0][None], N, axis=0)
    P = np.repeat((0.5 * (P0 + P0.T))[None], N, axis=0)
    true_states[:, 0], estimates[:, 0], covariances[:, 0] = x, xh, P
    for t in range(K):
        u = Up[t] - (xh - Xp[t]) @ gains[t].T
        norm = np.sqrt(np.einsum("ri,ri->r", u, u))
        over = norm > r_u
        u[over] *= (r_u / norm[over])[:, None]
        x = x + u + W[:, t]
        d = x[:, None, :2] - lm
        r2 = np.einsum("rli,rli->rl", d, d)
        z = 0.5 * r2 + np.sqrt(sigma + c * r2) * NU[:, t]
        xh, P = update(xh + u, P + Sw, z)
        true_states[:, t + 1], estimates[:, t + 1], covariances[:, t + 1] = x, xh, P
    E = true_states - estimates
    nees = np.einsum("rti,rti->rt", E, np.linalg.solve(covariances, E[..., None])[..., 0])
    return BaselineResult(true_states, estimates, covariances,
                          np.einsum("rti,rti->t", E, E) / N, nees.mean(axis=0))


# ----------------------------------------------------------------------------- ours
def execution_for(filter: str) -> ExecutionSettings:
    """Our execution settings for a filter name (the IEKF capped at :data:`IEKF_ITERATIONS`)."""
    spec = check_filter("iekf", max_iterations=IEKF_ITERATIONS) if filter == "iekf" else filter
    return ExecutionSettings(filter=spec)


def ours(problem: PlanningProblem, plan_: Sequence[np.ndarray], runs: int, seed: int,
         filter: str = "ekf") -> Any:
    """Run the whole ``monte_carlo`` call (its defaults but the filter)."""
    X, U, P = plan_
    return monte_carlo(problem, X, U, P, MonteCarloSettings(runs=runs, seed=seed,
                                                            execution=execution_for(filter)))


# ----------------------------------------------------------------------------- helpers
def tlqg_plan() -> Tuple[PlanningProblem, Tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Return the range-squared scenario and its T-LQG plan ``(states, controls, planned_P)``."""
    p = load_scenario("paper_range_squared").validate()
    res = plan(p, PlanSettings(objective="tlqg"), p.initial_guess())
    return p, (res.states, res.controls, res.planned_P)


def straight_plan(K: int) -> Tuple[PlanningProblem, Tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``paper_range_squared`` with horizon K, ``r_u = 0.8``, the straight line evaluated."""
    p = load_scenario("paper_range_squared").copy(horizon=K, control_bound=0.8,
                                                  initial_controls=None).validate()
    ev = evaluate(p, straight_line_controls(p))
    return p, (ev.states, ev.controls, ev.evolution.P_post)


def _median_time(fn: Callable[[], Any], repeats: int) -> Tuple[float, Any]:
    times, out = [], None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _fmt_t(t: float) -> str:
    return f"{t * 1e3:8.1f} ms" if t < 1 else f"{t:8.2f} s "


def _rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b) if b else abs(a - b)


def _met(ok: bool) -> str:
    return "met" if ok else "NOT met"


def _list(text: str) -> List[int]:
    return [int(v) for v in text.split(",") if v.strip()]


# ----------------------------------------------------------------------------- sections
def section_filters(runs: int, seed: int, repeats: int) -> None:
    """Section 1: ours, (a) and (b) per filter on the K = 7 T-LQG plan."""
    p, pl = tlqg_plan()
    print(f"1. paper_range_squared T-LQG plan (K = {pl[1].shape[0]}), N = {runs} runs, "
          f"seed {seed}, median of {repeats}")
    print("   filter        ours   (a) plain (b) streams  ours/(a)  ours/(b)"
          "   sum tr MSE: ours        (a)           (b)     |(b)-ours|/ours")
    verdicts = []
    for name in BASELINE_FILTERS:
        ours(p, pl, 2, seed, name)  # warm-up: imports, caches
        baseline_monte_carlo(p, *pl, 2, seed=seed, filter=name)
        t_ours, mc = _median_time(lambda: ours(p, pl, runs, seed, name), repeats)
        t_a, ba = _median_time(lambda: baseline_monte_carlo(p, *pl, runs, seed=seed,
                                                            filter=name, noise="plain"), repeats)
        t_b, bb = _median_time(lambda: baseline_monte_carlo(p, *pl, runs, seed=seed,
                                                            filter=name, noise="streams"),
                               repeats)
        rel = _rel(bb.sum_mse_trace, mc.sum_mse_trace)
        print(f"   {name:<6} {_fmt_t(t_ours)} {_fmt_t(t_a)} {_fmt_t(t_b)} {t_ours / t_a:8.2f}x "
              f"{t_ours / t_b:8.2f}x   {mc.sum_mse_trace:13.10g} {ba.sum_mse_trace:13.10g} "
              f"{bb.sum_mse_trace:13.10g}  {rel:9.2e} {'ok' if rel <= CHECK_RTOL else 'DIFFERS'}")
        verdicts.append((name, t_ours, t_b))
    print(f"   targets (against (b), which draws ours' numbers; check: (b) = ours to "
          f"{CHECK_RTOL:g} relative):")
    for name, t_ours, t_b in verdicts:
        ratio_max, seconds = TARGETS[name]
        parts = []
        if ratio_max is not None:
            parts.append(f"ours <= {ratio_max:g}x (b): {t_ours / t_b:.2f}x "
                         f"{_met(t_ours <= ratio_max * t_b)}")
        parts.append(f"ours <= {seconds:g} s: {t_ours:.3f} s {_met(t_ours <= seconds)}")
        print(f"     {name:<6} " + ";  ".join(parts))


def _scan_row(label: str, runs: int, K: int, t_ours: float, t_b: float) -> str:
    steps = runs * K
    return (f"   {label:>8} {_fmt_t(t_ours)} {1e6 * t_ours / steps:9.2f} us "
            f"{_fmt_t(t_b)} {1e6 * t_b / steps:9.2f} us {t_ours / t_b:8.2f}x")


SCAN_HEADER = "      ours      per run-step  (b) streams per run-step  ours/(b)"


def section_runs(n_list: Sequence[int], seed: int, repeats: int) -> None:
    """Section 2: cost per run-step vs N at K = 7 (EKF)."""
    p, pl = tlqg_plan()
    K = pl[1].shape[0]
    print(f"\n2. Cost per run-step vs N (EKF, the T-LQG plan, K = {K}), median of {repeats}")
    print(f"         N {SCAN_HEADER}")
    for N in n_list:
        t_ours, _ = _median_time(lambda: ours(p, pl, N, seed), repeats)
        t_b, _ = _median_time(lambda: baseline_monte_carlo(p, *pl, N, seed=seed), repeats)
        print(_scan_row(f"{N:,}", N, K, t_ours, t_b))


def section_horizons(k_list: Sequence[int], runs: int, seed: int, repeats: int) -> None:
    """Section 3: cost per run-step vs K at N = ``runs`` (EKF, straight-line plans)."""
    print(f"\n3. Cost per run-step vs K (EKF, straight-line plans, r_u = 0.8), N = {runs}, "
          f"median of {repeats}")
    print(f"         K {SCAN_HEADER}")
    for K in k_list:
        p, pl = straight_plan(K)
        t_ours, _ = _median_time(lambda: ours(p, pl, runs, seed), repeats)
        t_b, _ = _median_time(lambda: baseline_monte_carlo(p, *pl, runs, seed=seed), repeats)
        print(_scan_row(f"{K:,}", runs, K, t_ours, t_b))


def memory_child(which: str, runs: int, seed: int) -> Dict[str, float]:
    """In a fresh process: peak-RSS growth over one call, then the tracemalloc peak of another."""
    p, pl = tlqg_plan()

    def call() -> Any:
        if which == "ours":
            return ours(p, pl, runs, seed)
        return baseline_monte_carlo(p, *pl, runs, seed=seed)

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    call()
    elapsed = time.perf_counter() - t0
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()
    try:
        call()
        traced = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return {"rss_growth": 1024.0 * (rss1 - rss0), "traced_peak": float(traced),
            "elapsed": elapsed}  # ru_maxrss is in KiB on Linux


def section_memory(runs: int, seed: int) -> None:
    """Section 4: peak memory of ours and (b) at N = ``runs``, K = 7, each in a child process."""
    print(f"\n4. Peak memory, N = {runs:,}, K = 7 (EKF, the T-LQG plan), fresh process each")
    print("              peak RSS growth   tracemalloc peak     wall (1st call)")
    for which in ("ours", "(b) streams"):
        out = subprocess.run(
            [sys.executable, __file__, "--memory-child", "ours" if which == "ours" else "b",
             "--memory-runs", str(runs), "--seed", str(seed)],
            capture_output=True, text=True, check=False)
        if out.returncode != 0:
            print(f"   {which:<11} failed: {out.stderr.strip().splitlines()[-1:]}")
            continue
        m = json.loads(out.stdout.strip().splitlines()[-1])
        peak = max(m["rss_growth"], m["traced_peak"])
        verdict = f"   target < 1 GB: {_met(peak < MEMORY_TARGET)}" if which == "ours" else ""
        print(f"   {which:<11} {m['rss_growth'] / 2**20:12.1f} MiB {m['traced_peak'] / 2**20:12.1f}"
              f" MiB   {_fmt_t(m['elapsed'])}{verdict}")


def main(argv: Any = None) -> None:
    """Print the four sections."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="2 repeats (1 in the scans), no N = 100,000, no memory section")
    ap.add_argument("--runs", type=int, default=2000, help="N of section 1 (default 2000)")
    ap.add_argument("--repeats", type=int, default=7, help="section 1 repeats (default 7)")
    ap.add_argument("--scan-repeats", type=int, default=3, help="sections 2-3 (default 3)")
    ap.add_argument("--n-list", default="100,1000,10000,100000", help="section 2's N")
    ap.add_argument("--k-list", default="7,100,1000", help="section 3's K")
    ap.add_argument("--k-runs", type=int, default=2000, help="section 3's N (default 2000)")
    ap.add_argument("--memory-runs", type=int, default=100_000, help="section 4's N")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sections", default="1234", help="which sections to run (default 1234)")
    ap.add_argument("--memory-child", choices=("ours", "b"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.memory_child:
        print(json.dumps(memory_child(args.memory_child, args.memory_runs, args.seed)))
        return
    n_list, k_list = _list(args.n_list), _list(args.k_list)
    if args.quick:
        args.repeats, args.scan_repeats = 2, 1
        n_list = [N for N in n_list if N < 100_000]
        args.sections = args.sections.replace("4", "")
    t0 = time.perf_counter()
    print(f"== Monte Carlo, ours vs batched numpy; load average at start "
          f"{os.getloadavg()[0]:.2f}, numpy {np.__version__}")
    if "1" in args.sections:
        section_filters(args.runs, args.seed, args.repeats)
    if "2" in args.sections:
        section_runs(n_list, args.seed, args.scan_repeats)
    if "3" in args.sections:
        section_horizons(k_list, args.k_runs, args.seed, args.scan_repeats)
    if "4" in args.sections:
        section_memory(args.memory_runs, args.seed)
    print(f"\n(load average at end {os.getloadavg()[0]:.2f}; total "
          f"{time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
