"""The per-run closed loop of the Monte Carlo before issue 21, kept as the tests' reference.

A transcription of the arithmetic of the per-run execution of commit de6f3c6 (``BeliefEKF``,
``iekf_update``, ``slr_update``, ``LQGTracker``, ``RobotSimulator``, ``ConsistencyMonitor``,
``ReplanTrigger``, ``ReplanningLoop``, ``execute_run``), trimmed to what one run needs. It
imports from the core only the models, the planning layer and the pure-math consistency
functions, never the filters or the loops the batched implementation replaces, so that
:func:`reference_run` stays an independent reference for ``monte_carlo`` run by run, step by
step, for every filter, with the gate and with replanning
(``test_monte_carlo_equivalence.py``). One run ``i`` of a Monte Carlo from ``seed`` is
``reference_run(..., seed=seed + i)``.

The run, for ``t = 0..K-1`` (``docs/ARCHITECTURE.md``, "Time indexing")::

    l_true = l + delta, delta_l ~ N(0, Sigma_l)    default_rng(SeedSequence(seed, spawn_key=(1,)))
                                                   (no beacon covariances: l_true = l)
    rng = default_rng(seed); x_0 ~ N(start_mean, Sigma_x0)         (multivariate_normal, eigh)
    u_t      = clip(u^p_t - L_t (x_hat_t - x^p_t), r_u)             L_t: LQR along the plan
    x_{t+1}  = f(x_t, u_t, w_t),  w_t ~ N(0, Sigma_w)               then nu ~ N(0, I_{n_z})
    z_{t+1}  = h(x_{t+1}; l_true) + sqrt(R_s,ii(x_{t+1})) nu        none for a bearing on a landmark
               (R_s without the beacon term; bearing rows wrapped to [-pi, pi))
    x_hat, P = filterpy EKF predict with f; update (ekf | iekf | slr), gated at chi2.ppf(q, dim),
               the innovations of the bearing rows wrapped; the model's folded R and mapped l
    then, with a policy, replan from (x_hat_{t+1}, P_{t+1}) when the trigger fires.
"""
from __future__ import annotations

from collections import deque
from typing import Any, Dict, List, Mapping, Optional

import numpy as np
import scipy.linalg
import scipy.stats
from filterpy.kalman import ExtendedKalmanFilter

from og_planner.core.estimation.consistency import (
    chi2_band,
    goal_ball_distance,
    nees,
    nis_quantile,
    within_sigma,
)
from og_planner.core.models.errors import ObservationSingularityError, ProblemError
from og_planner.core.models.observation_model import make_observation_model
from og_planner.core.models.problem import PlanningProblem, straight_line_controls
from og_planner.core.planning.feedback import (
    DEFAULT_LQR_CONTROL_WEIGHT,
    DEFAULT_LQR_STATE_WEIGHT,
    lqr_gains,
    resolve_weight,
)
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.plan_result import evaluate

#: The monitor of every run: ``ConsistencyMonitor``'s defaults with the Monte Carlo's tails.
MONITOR = {'window': 10, 'probability': 0.99, 'max_gated_fraction': 0.5,
           'max_inconsistent_fraction': 0.1, 'tails': 'upper'}
#: ``ReplanPolicy``'s defaults.
POLICY = {'mode': 'none', 'period': 10, 'nis_window': 5, 'nis_probability': 0.99,
          'sigma_bound': 3.0, 'min_remaining': 2, 'on_failure': 'continue'}
IEKF_MAX_ITERATIONS, IEKF_TOLERANCE = 20, 1e-10


def _sym(P: np.ndarray) -> np.ndarray:
    return 0.5 * (P + P.T)


class _ModelEKF(ExtendedKalmanFilter):
    """filterpy's EKF whose state prediction is the motion model's ``f(x, u, 0)``."""

    def __init__(self, motion: Any, dim_z: int) -> None:
        super().__init__(dim_x=motion.n_x, dim_z=dim_z, dim_u=motion.n_u)
        self.motion = motion

    def predict_x(self, u=0) -> None:  # filterpy hook
        self.x = np.asarray(self.motion.f(self.x, u), dtype=float)


def _quadrature(name: str, n: int = 2):
    """Return the ``n``-D rule (``n`` = 2: the position's; 3: with the heading)."""
    s3 = np.sqrt(3.0)
    if name == 'ut':
        xi = np.vstack([np.zeros(n)] + [sign * s3 * np.eye(n)[k] for k in range(n)
                                        for sign in (1.0, -1.0)])
        return xi, np.array([(3.0 - n) / 3.0] + [1.0 / 6.0] * (2 * n))
    grids = np.meshgrid(*([[-s3, 0.0, s3]] * n), indexing='ij')
    wts = np.meshgrid(*([np.array([1.0, 4.0, 1.0]) / 6.0] * n), indexing='ij')
    return (np.stack([g.ravel() for g in grids], axis=1),
            np.prod(np.stack([g.ravel() for g in wts], axis=1), axis=1))


def _wrap(a):
    return np.mod(a + np.pi, 2.0 * np.pi) - np.pi


def _slr_update(xp, Pp, z, obs, R, residual, quadrature):
    """Gauss-Hermite (statistically linearized) update over ``N(x^-, P^-)`` (eq. LA-4).

    Over the position, and the heading when a bearing row is relative to it (the unicycle):
    the components ``h`` depends on; bearings continuous around ``h(x^-)``.
    """
    heading = obs.heading_index is not None and bool(np.any(obs.angular))
    dims = [0, 1, obs.heading_index] if heading else [0, 1]
    xi, w = _quadrature(quadrature, len(dims))
    Lc = np.linalg.cholesky(Pp[np.ix_(dims, dims)])
    Xs = np.repeat(xp[None, :], xi.shape[0], axis=0)
    Xs[:, dims] = Xs[:, dims] + xi @ Lc.T
    if obs.heading_index is None and obs.kind != 'range_bearing':  # the code of de6f3c6
        d = Xs[:, None, :2] - obs.landmarks[None]
        if obs.kind == 'range':
            y = np.sqrt(np.einsum('jli,jli->jl', d, d))
        elif obs.kind == 'range_squared':
            y = 0.5 * np.einsum('jli,jli->jl', d, d)
        else:  # bearings continuous around h(x^-)
            y0 = obs.h(xp)
            y = y0 + np.mod(np.arctan2(d[..., 1], d[..., 0]) - y0 + np.pi, 2.0 * np.pi) - np.pi
    else:  # h of each node (per state), bearing rows continuous around h(x^-)
        y0 = obs.h(xp)
        y = np.array([obs.h(X) for X in Xs])
        y = np.where(obs.angular, y0 + _wrap(y - y0), y)
    # A copy, as the old code's rows y[:, rows] (BLAS rounds by alignment: bit-equal so).
    y = y[:, np.arange(y.shape[1])]
    ybar = w @ y
    M = (w[:, None] * y).T @ xi
    Dy = y - ybar
    Om = _sym((w[:, None] * Dy).T @ Dy - M @ M.T)
    Hb = np.zeros((y.shape[1], xp.size))
    Hb[:, dims] = M @ np.linalg.inv(Lc)
    Re = R + Om
    PHT = Pp @ Hb.T
    K = PHT @ np.linalg.inv(Hb @ PHT + Re)
    x = xp + K @ residual(z, ybar)
    I_KH = np.eye(xp.size) - K @ Hb
    return x, _sym(I_KH @ Pp @ I_KH.T + K @ Re @ K.T)


def _iekf_update(xp, Pp, z, h, H, R, residual, max_iterations, tolerance):
    """Gauss-Newton iterated update (Bell & Cathey 1993), Joseph form with the last gain."""
    x_i = xp
    Hi = H(x_i)
    for it in range(1, int(max_iterations) + 1):
        PHT = Pp @ Hi.T
        K = PHT @ np.linalg.inv(Hi @ PHT + R)
        Hk = Hi
        x_new = xp + K @ (residual(z, h(x_i)) - Hi @ (xp - x_i))
        if it == max_iterations or float(np.linalg.norm(x_new - x_i)) <= tolerance:
            break
        try:
            Hi = H(x_new)
        except ProblemError:  # an iterate on a landmark: keep the last full step
            break
        x_i = x_new
    I_KH = np.eye(xp.size) - K @ Hk
    return x_new, _sym(I_KH @ Pp @ I_KH.T + K @ R @ K.T)


class _Filter:
    """The old ``BeliefEKF``: filterpy's EKF, predict with ``f``, gated (iterated/SLR) update."""

    def __init__(self, problem, x0, P0, gate, name, max_iterations, tolerance, quadrature):
        self.motion, self.obs = problem.motion(), problem.observation()
        self.Sw = np.asarray(problem.process_noise, dtype=float)
        self.gate, self.name, self.quadrature = gate, name, quadrature
        self.max_iterations, self.tolerance = max_iterations, tolerance
        self.kf = _ModelEKF(self.motion, self.obs.n_z)
        self.kf.x = np.array(x0, dtype=float)
        self.kf.P = _sym(np.asarray(P0, dtype=float))
        self.P_prior = self.kf.P.copy()

    @property
    def x(self) -> np.ndarray:
        return np.array(self.kf.x, dtype=float).reshape(-1)

    @property
    def P(self) -> np.ndarray:
        return np.array(self.kf.P, dtype=float)

    def residual(self, z, hx):
        nu = np.subtract(z, hx)
        return np.where(self.obs.angular, _wrap(nu), nu)  # the bearing rows wrapped

    def predict(self, u) -> None:
        x = self.x
        G = self.motion.G(x, u)
        self.kf.F = self.motion.A(x, u)
        self.kf.Q = G @ self.Sw @ G.T
        self.kf.predict(u)
        self.kf.P = _sym(self.kf.P)
        self.P_prior = self.kf.P.copy()

    def update(self, z):
        """Return ``(applied, gated, nis, dim)``; predict-only when gated or not usable."""
        obs, dim = self.obs, int(z.size)
        threshold = nis_quantile(self.gate, dim) if self.gate is not None else float('inf')
        x = self.x
        try:
            H, R = obs.H(x), obs.R(x)
            nu = self.residual(z, obs.h(x))
        except ProblemError:  # x^- on a landmark: H undefined
            return False, False, float('nan'), dim
        S = _sym(H @ self.kf.P @ H.T + R)
        try:
            nis = float(nu @ scipy.linalg.solve(S, nu, assume_a='pos'))
        except (np.linalg.LinAlgError, ValueError):  # S not positive definite
            return False, False, float('nan'), dim
        if nis > threshold:
            return False, True, nis, dim
        if self.name == 'ekf':
            self.kf.update(z, HJacobian=obs.H, Hx=obs.h, R=R, residual=self.residual)
        elif self.name == 'slr':
            try:
                self.kf.x, self.kf.P = _slr_update(x, self.kf.P, z, obs, R, self.residual,
                                                   self.quadrature)
            except np.linalg.LinAlgError:
                return False, False, nis, dim
        else:
            self.kf.x, self.kf.P = _iekf_update(x, self.kf.P, z, obs.h, obs.H, R, self.residual,
                                                self.max_iterations, self.tolerance)
        self.kf.x = np.asarray(self.kf.x, dtype=float).reshape(-1)
        self.kf.P = _sym(self.kf.P)
        return True, False, nis, dim


class _Monitor:
    """The old ``ConsistencyMonitor``: sliding NIS windows, gated steps, the verdict."""

    def __init__(self, window, probability, max_gated_fraction, max_inconsistent_fraction,
                 tails):
        self.window, self.probability, self.tails = int(window), float(probability), tails
        self.max_gated, self.max_inconsistent = max_gated_fraction, max_inconsistent_fraction
        self.nis: deque = deque(maxlen=self.window)
        self.steps = self.updates = self.gated = self.windows = self.inconsistent = 0
        self.nonfinite = False
        self.nees: List[float] = []

    def record(self, applied, gated, nis, dim) -> None:
        self.steps += 1
        self.gated += bool(gated)
        if not (applied and dim > 0):
            return
        if not np.isfinite(nis):
            self.nonfinite = True
            return
        self.updates += 1
        self.nis.append((nis, dim))
        if len(self.nis) == self.window:
            self._judge()

    def _judge(self) -> None:
        total, dof = float(sum(v for v, _ in self.nis)), int(sum(d for _, d in self.nis))
        lo, hi = chi2_band(self.probability, dof)
        self.windows += 1
        if not ((lo <= total <= hi) if self.tails == 'both' else total <= hi):
            self.inconsistent += 1

    def verdict(self, x, P, goal, radius, steps, confidence, goal_cov) -> Dict[str, Any]:
        if self.windows == 0 and self.nis:
            self._judge()  # shorter than the window: one partial window
        reasons = []
        if self.windows and self.inconsistent / self.windows > self.max_inconsistent:
            reasons.append('NIS inconsistent')
        if (self.gated / steps if steps else 0.0) > self.max_gated:
            reasons.append('gated')
        g = np.asarray(goal, dtype=float).reshape(-1)
        k = g.size
        if self.nonfinite or not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            reasons.append('not finite')
        maha = float(np.sqrt(goal_ball_distance(x[:k], goal_cov[:k, :k], g, radius)))
        if not maha <= float(np.sqrt(scipy.stats.chi2.ppf(confidence, k))):
            reasons.append('goal ball')
        finite = [v for v in self.nees if np.isfinite(v)]
        return {'success': not reasons, 'reasons': reasons, 'steps': steps,
                'updates': self.updates, 'windows': self.windows,
                'inconsistent_windows': self.inconsistent, 'gated_steps': self.gated,
                'goal_mahalanobis': maha,
                'mean_nees': float(np.mean(finite)) if finite else None}


class _Trigger:
    """The old ``ReplanTrigger``: every ``period`` steps, or the NIS window / deviation."""

    def __init__(self, policy: Dict[str, Any], X, P, start: int) -> None:
        self.p = policy
        self.nis: deque = deque(maxlen=int(policy['nis_window']))
        self.reset(X, P, start)

    def reset(self, X, P, start: int) -> None:
        self.X, self.P, self.start = X, P, int(start)
        self.end = self.start + X.shape[0] - 1
        self.nis.clear()

    def observe(self, step, outcome, x_hat) -> bool:
        p = self.p
        applied, _, nis, dim = outcome
        if applied and dim > 0 and np.isfinite(nis):
            self.nis.append((nis, dim))
        if p['mode'] == 'none' or self.end - step < p['min_remaining']:
            return False
        if p['mode'] == 'every':
            return step % p['period'] == 0
        if len(self.nis) == p['nis_window']:
            total, dof = float(sum(v for v, _ in self.nis)), int(sum(d for _, d in self.nis))
            lo, hi = chi2_band(p['nis_probability'], dof)
            if not lo <= total <= hi:
                return True
        if np.isfinite(p['sigma_bound']):
            e = x_hat - self.X[step - self.start]
            try:
                d = float(np.sqrt(max(float(e @ np.linalg.solve(self.P[step - self.start], e)),
                                      0.0)))
            except np.linalg.LinAlgError:
                d = float('nan')
            return bool(np.isfinite(d) and d > p['sigma_bound'])
        return False


def _gains(problem: PlanningProblem, X, U, Wx, Wu) -> List[np.ndarray]:
    A, B, _ = problem.motion().jacobians(X, U)
    return lqr_gains(list(A), list(B), Wx, Wu)


def _replan(problem, U_plan, start, objective, measure, step, x_hat, P, Wx, Wu):
    """Replan as the old ``make_replan_request`` and ``core_replanner``; None on failure."""
    i, K = step - start, start + U_plan.shape[0]
    try:
        new = problem.copy(start_mean=x_hat.tolist(), initial_covariance=_sym(P).tolist(),
                           horizon=int(U_plan.shape[0] - i), initial_controls=None)
        warm = straight_line_controls(new) if objective == 'initial' else U_plan[i:].copy()
        new.initial_controls = np.asarray(warm, dtype=float)
        new.validate()
        res = (evaluate(new, warm) if objective == 'initial'
               else plan(new, PlanSettings(objective=objective, measure=measure), warm))
        Pn = res.planned_P
        if res.status not in ('converged', 'evaluated') or Pn is None \
                or not np.all(np.isfinite(Pn)) or not np.all(np.isfinite(res.controls)):
            return None
        X, U, Pn = (np.asarray(a, dtype=float) for a in (res.states, res.controls, Pn))
        if U.shape != (K - step, U_plan.shape[1]) or X.shape[0] != K - step + 1 \
                or not np.all(np.isfinite(X)):
            return None
        return X, U, Pn, _gains(new, X, U, Wx, Wu)
    except ProblemError:
        return None


def reference_run(problem: PlanningProblem, states: Any, controls: Any, planned_P: Any, *,
                  seed: int, filter: str = 'ekf', iekf_max_iterations: Optional[int] = None,
                  iekf_tolerance: Optional[float] = None, quadrature: str = 'gh',
                  gate_probability: Optional[float] = None, replan: Any = None,
                  objective: Optional[str] = None, measure: Optional[str] = None,
                  simulate_noise: bool = True,
                  lqr_state_weight=DEFAULT_LQR_STATE_WEIGHT,
                  lqr_control_weight=DEFAULT_LQR_CONTROL_WEIGHT,
                  consistency: Optional[Mapping[str, Any]] = None,
                  goal_confidence: float = 0.99) -> Dict[str, Any]:
    """One closed-loop execution of a plan, as the per-run loop of commit de6f3c6 ran it.

    Parameters
    ----------
    problem : PlanningProblem
        The true system and the models (validated).
    states, controls, planned_P : array_like
        The plan, ``(K + 1, n_x)``, ``(K, n_u)``, ``(K + 1, n_x, n_x)``; the filter starts at
        ``(states[0], planned_P[0])``.
    seed : int
        ``numpy.random.default_rng(seed)`` draws ``x_0``, then per step ``w_t`` and ``nu``.
    filter : {"ekf", "iekf", "slr"}
    iekf_max_iterations, iekf_tolerance, quadrature : optional
        The iterated EKF's cap and tolerance (defaults 20 and 1e-10), SLR's quadrature.
    gate_probability : float, optional
        The Mahalanobis gate (None: off).
    replan : dict or ReplanPolicy, optional
        The policy's fields (over :data:`POLICY`); with ``objective`` (and ``measure``).
    simulate_noise : bool
        False: ``x_0 = start_mean``, no noise, nothing drawn.
    lqr_state_weight, lqr_control_weight, consistency, goal_confidence : optional
        The execution settings (consistency over :data:`MONITOR`).

    Returns
    -------
    dict
        ``true_states``, ``estimates`` (K + 1, n), ``covariances`` (K + 1, n, n), ``controls``
        (K, n_u), ``nees`` (K + 1,), ``singular_steps``, ``not_updated_steps`` (lists of
        steps; gated steps count as not updated, as they did), ``events`` [(step, ok)],
        ``aborted``, ``verdict`` (dict: success, reasons, updates, windows,
        inconsistent_windows, gated_steps, ...), ``within_sigma``.
    """
    motion, obs = problem.motion(), problem.observation()
    X = np.asarray(states, dtype=float)
    U = np.asarray(controls, dtype=float)
    P = np.asarray(planned_P, dtype=float)
    K, n = U.shape[0], motion.n_x
    if isinstance(replan, Mapping) or replan is None:
        policy = {**POLICY, **dict(replan or {})}
    else:
        policy = {k: getattr(replan, k) for k in POLICY}
    cap = iekf_max_iterations or (IEKF_MAX_ITERATIONS if filter == 'iekf' else 1)
    tol = IEKF_TOLERANCE if iekf_tolerance is None else iekf_tolerance
    Wx = resolve_weight(lqr_state_weight, n, 'lqr_state_weight')
    Wu = resolve_weight(lqr_control_weight, motion.n_u, 'lqr_control_weight')
    Sx0 = np.asarray(problem.initial_covariance, dtype=float)
    Sw = np.asarray(problem.process_noise, dtype=float)

    true = np.full((K + 1, n), np.nan)
    est = np.full((K + 1, n), np.nan)
    cov = np.full((K + 1, n, n), np.nan)
    executed = np.full((K, motion.n_u), np.nan)
    values = np.full(K + 1, np.nan)
    singular: List[int] = []
    not_updated: List[int] = []
    events: List[tuple] = []
    # The true beacons: drawn once per run from a stream of their own (issue 17).
    beacons = np.array(obs.landmarks, dtype=float)
    if simulate_noise and obs.landmark_covariances is not None:
        beacon_rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,)))
        beacons = beacons + np.array([beacon_rng.multivariate_normal(np.zeros(2), c,
                                                                      method='eigh')
                                      for c in obs.landmark_covariances])
    sensor = make_observation_model(obs.kind, beacons, obs.variance, obs.landmark_ids,
                                    obs.distance_coeff, obs.bearing_variance, None,
                                    obs.heading_index)
    rng = np.random.default_rng(seed)
    x = (rng.multivariate_normal(np.asarray(problem.start_mean, dtype=float), Sx0,
                                 method='eigh')
         if simulate_noise else np.array(problem.start_mean, dtype=float))
    true[0] = x
    ekf = _Filter(problem, X[0], P[0], gate_probability, filter, cap, tol, quadrature)
    monitor = _Monitor(**{**MONITOR, **dict(consistency or {})})
    gains, plan_X, plan_U, start = _gains(problem, X, U, Wx, Wu), X, U, 0
    trigger = _Trigger(policy, X, P, 0)
    est[0], cov[0] = ekf.x, ekf.P
    aborted: Optional[str] = None
    last, goal_cov = 0, ekf.P
    for t in range(K):
        if aborted is not None:
            break
        i = t - start
        u = plan_U[i] - gains[i] @ (ekf.x - plan_X[i])
        norm = float(np.linalg.norm(u))
        if norm > problem.control_bound and norm != 0.0:
            u = u * (problem.control_bound / norm)
        # The true system: w, then nu (drawn also when the step turns out singular).
        if simulate_noise:
            w = rng.multivariate_normal(np.zeros(Sw.shape[0]), Sw, method='eigh')
            nu = rng.standard_normal(obs.n_z)
        else:
            w, nu = np.zeros(Sw.shape[0]), np.zeros(obs.n_z)
        x = np.asarray(motion.f(x, u, w), dtype=float).reshape(-1)
        try:
            sensor.check_measurable(x)
            z = np.asarray(sensor.h(x), dtype=float) + np.sqrt(np.diag(sensor.R(x))) * nu
            z = np.where(obs.angular, _wrap(z), z)  # a bearing sensor's values are wrapped
        except ObservationSingularityError:
            z = None
        ekf.predict(u)
        if z is None:
            outcome = (False, False, float('nan'), 0)
            singular.append(t + 1)
        else:
            outcome = ekf.update(z)
            if not outcome[0]:
                not_updated.append(t + 1)
        monitor.record(*outcome)
        step = t + 1
        finite = bool(np.all(np.isfinite(ekf.kf.x)) and np.all(np.isfinite(ekf.kf.P)))
        if step < K and finite and trigger.observe(step, outcome, ekf.x):
            new = _replan(problem, plan_U, start, objective, measure, step, ekf.x, ekf.P,
                          Wx, Wu)
            if new is not None:
                plan_X, plan_U, plan_P, gains = new
                start = step
                trigger.reset(plan_X, plan_P, step)
                events.append((step, True))
            else:
                trigger.nis.clear()
                events.append((step, False))
                if policy['on_failure'] == 'abort':
                    aborted = f'replan at step {step} failed'
        executed[t], true[t + 1] = u, x
        est[t + 1], cov[t + 1] = ekf.x, ekf.P
        goal_cov, last = ekf.P_prior, t + 1
    for t in range(last + 1):
        try:
            values[t] = nees(true[t], est[t], cov[t])
        except (np.linalg.LinAlgError, ValueError):
            values[t] = np.nan
        if t > 0:
            monitor.nees.append(float(values[t]))
    verdict = monitor.verdict(est[last], cov[last], problem.goal, problem.goal_radius, last,
                              goal_confidence, goal_cov)
    if aborted is not None:
        verdict['success'] = False
        verdict['reasons'].insert(0, 'aborted')
    return {'true_states': true, 'estimates': est, 'covariances': cov, 'controls': executed,
            'nees': values, 'singular_steps': singular, 'not_updated_steps': not_updated,
            'events': events, 'aborted': aborted, 'verdict': verdict,
            'within_sigma': aborted is None and within_sigma(true[K], est[K], cov[K])}
