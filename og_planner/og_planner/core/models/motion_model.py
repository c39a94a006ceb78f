"""Motion models ``x_{t+1} = f(x_t, u_t, w_t)`` with analytic Jacobians.

Paper Section II, eq. (non-linear system equations) and the linearization
(eq. linearized system)::

    A_t = df/dx,   B_t = df/du,   G_t = df/dw     at (x^p_t, u^p_t, 0).

Two models are provided:

* :class:`SingleIntegrator` - the paper's example system (Section III,
  eq. example system equations) ``x_{t+1} = x_t + u_t + w_t`` so that
  ``A = B = G = I``.
* :class:`Unicycle` - state ``(x, y, theta)``, control ``(v, omega)``::

      x+     = x + v cos(theta) dt
      y+     = y + v sin(theta) dt
      theta+ = theta + omega dt          (+ additive 3-dim noise w, G = I)

Besides the per-point protocol (``f``, ``A``, ``B``, ``G``) each model offers
batched helpers used by the planner's adjoint gradients (all vectorised over
the horizon): :meth:`rollout`, :meth:`jacobians`, :meth:`jacobian_vjp` and
:meth:`state_vjp`.
"""

from __future__ import annotations

from typing import Optional, Protocol, Tuple, runtime_checkable

import numpy as np

from og_planner.core.models.errors import ProblemError

__all__ = [
    "MotionModel",
    "SingleIntegrator",
    "Unicycle",
    "make_motion_model",
    "MOTION_MODELS",
]

MOTION_MODELS = ("single_integrator", "unicycle")


@runtime_checkable
class MotionModel(Protocol):
    """Protocol of a discrete-time motion model (paper eq. 1a).

    Attributes
    ----------
    name : str
        Registry name (see :data:`MOTION_MODELS`).
    n_x, n_u, n_w : int
        State, control and process-noise dimensions.  The first two state
        components are the planar position used by observations and goals.
    """

    name: str
    n_x: int
    n_u: int
    n_w: int
    #: State index of the heading (bearings are relative to it), or None.
    heading_index: Optional[int]

    def f(self, x: np.ndarray, u: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
        """Next state ``f(x, u, w)`` (``w = 0`` when omitted).

        Batched over leading axes: ``x`` (..., n_x), ``u`` (..., n_u), ``w`` (..., n_w) give
        (..., n_x) (the closed loop steps N runs at once).
        """
        ...

    def A(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """State Jacobian ``df/dx`` at ``(x, u, 0)``, shape ``(n_x, n_x)``."""
        ...

    def B(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Control Jacobian ``df/du`` at ``(x, u, 0)``, shape ``(n_x, n_u)``."""
        ...

    def G(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Noise Jacobian ``df/dw`` at ``(x, u, 0)``, shape ``(n_x, n_w)``."""
        ...

    # -- batched methods (the planner, the tracker and the Monte Carlo call these) ------
    def rollout(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Nominal trajectory ``X[0] = x0``, ``X[t+1] = f(X[t], U[t], 0)``, shape ``(K+1, n_x)``."""
        ...

    def jacobians(self, X: np.ndarray, U: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``A_t, B_t, G_t`` for ``t = 0..K-1`` at ``(X[t], U[t])``.

        Shapes ``(K, n_x, n_x)``, ``(K, n_x, n_u)``, ``(K, n_x, n_w)``. The rows need not be a
        trajectory: N runs' ``(x_hat, u)`` give the N runs' Jacobians.
        """
        ...

    def state_vjp(self, A: np.ndarray, B: np.ndarray, xbar: np.ndarray) -> np.ndarray:
        """``dJ/du_t`` from the direct sensitivities ``xbar[t] = dJ/dx_t``, shape ``(K, n_u)``."""
        ...

    def jacobian_vjp(self, X: np.ndarray, U: np.ndarray, Abar: np.ndarray | None,
                     Gbar: np.ndarray | None, Bbar: np.ndarray | None = None
                     ) -> Tuple[np.ndarray, np.ndarray]:
        """Gradient of ``sum_t <Abar_t, A_t> + <Gbar_t, G_t> + <Bbar_t, B_t>`` (x_t, u_t)."""
        ...

    def max_step(self, control_bound: float) -> float:
        """Largest position change in one step when ``||u|| <= control_bound``."""
        ...

    def straight_line_controls(self, x0: np.ndarray, goal: np.ndarray, K: int,
                               control_bound: Optional[float] = None) -> np.ndarray:
        """Return an initial guess of controls driving the position to ``goal`` in ``K`` steps.

        Within ``||u|| <= control_bound`` where the model can keep it, when given.
        """
        ...

    def partial(self, fraction: float) -> "MotionModel":
        """Return the same model over ``fraction`` (0 < fraction <= 1) of one step, controls held.

        Timed execution predicts and simulates between the plan's steps with it; the process
        noise over the fraction is ``fraction * Sigma_w`` (a Wiener process; the caller
        scales it).
        """
        ...

    def step_duration(self, control_rate: float) -> float:
        """Duration of one step [s]: the model's own ``dt``, or ``1 / control_rate``."""
        ...


def _check_fraction(fraction: float) -> float:
    fraction = float(fraction)
    if not np.isfinite(fraction) or not 0.0 < fraction <= 1.0:
        raise ProblemError.for_field("fraction", fraction, "must be in (0, 1]")
    return fraction


def rollout_by_steps(motion: "MotionModel", x0: np.ndarray, U: np.ndarray) -> np.ndarray:
    """``X[0] = x0``, ``X[t+1] = f(X[t], U[t], 0)``: the rollout of any model with ``f``."""
    U = np.asarray(U, dtype=float)
    X = np.empty((U.shape[0] + 1, motion.n_x))
    X[0] = x0
    for t in range(U.shape[0]):
        X[t + 1] = motion.f(X[t], U[t])
    return X


class _BatchedModel:
    """Shared batched helpers; subclasses implement the per-model parts."""

    name: str = ""
    n_x: int = 0
    n_u: int = 0
    n_w: int = 0
    #: True when ``A``, ``B`` and ``G`` do not depend on ``(x, u)``.
    constant_jacobians: bool = False
    #: True when ``A = B = G = I`` (lets callers skip the products).
    identity_dynamics: bool = False
    #: State index of the heading, or None (no heading: bearings are map-frame directions).
    heading_index: Optional[int] = None

    # -- batched API ---------------------------------------------------------------
    def rollout(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Nominal trajectory with ``w = 0``.

        Parameters
        ----------
        x0 : ndarray, shape (n_x,)
        U : ndarray, shape (K, n_u)

        Returns
        -------
        ndarray, shape (K + 1, n_x)
            ``X[0] = x0``, ``X[t+1] = f(X[t], U[t], 0)``.
        """
        return rollout_by_steps(self, x0, U)

    def jacobians(
        self, X: np.ndarray, U: np.ndarray
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``A_t, B_t, G_t`` for ``t = 0..K-1`` at ``(X[t], U[t])``.

        Returns
        -------
        A : ndarray, shape (K, n_x, n_x)
        B : ndarray, shape (K, n_x, n_u)
        G : ndarray, shape (K, n_x, n_w)
        """
        K = U.shape[0]
        A = (np.stack([self.A(X[t], U[t]) for t in range(K)]) if K
             else np.zeros((0, self.n_x, self.n_x)))
        B = (np.stack([self.B(X[t], U[t]) for t in range(K)]) if K
             else np.zeros((0, self.n_x, self.n_u)))
        G = (np.stack([self.G(X[t], U[t]) for t in range(K)]) if K
             else np.zeros((0, self.n_x, self.n_w)))
        return A, B, G

    def state_vjp(
        self, A: np.ndarray, B: np.ndarray, xbar: np.ndarray
    ) -> np.ndarray:
        """Back-propagate state sensitivities through the dynamics.

        Given ``xbar[t] = dJ/dx_t`` (direct, partial) for ``t = 0..K``, return
        ``dJ/du_t`` through ``x_{t+1} = f(x_t, u_t)``: with the co-state
        ``lam_K = xbar_K``, ``lam_t = xbar_t + A_t^T lam_{t+1}``,
        ``ubar_t = B_t^T lam_{t+1}``.  O(K n^2).

        Parameters
        ----------
        A : ndarray, shape (K, n_x, n_x)
        B : ndarray, shape (K, n_x, n_u)
        xbar : ndarray, shape (K + 1, n_x)

        Returns
        -------
        ndarray, shape (K, n_u)
        """
        K = B.shape[0]
        ubar = np.empty((K, B.shape[2]))
        lam = xbar[K].copy()
        for t in range(K - 1, -1, -1):
            ubar[t] = B[t].T @ lam
            lam = xbar[t] + A[t].T @ lam
        return ubar

    def jacobian_vjp(
        self, X: np.ndarray, U: np.ndarray, Abar: np.ndarray | None, Gbar: np.ndarray | None,
        Bbar: np.ndarray | None = None,
    ) -> Tuple[np.ndarray, np.ndarray]:
        """Gradient of ``sum_t <Abar_t, A(x_t,u_t)> + <Gbar_t, G(x_t,u_t)> + <Bbar_t, B(x_t,u_t)>``.

        Parameters
        ----------
        X : ndarray, shape (K + 1, n_x)
        U : ndarray, shape (K, n_u)
        Abar : ndarray, shape (K, n_x, n_x) or None
        Gbar : ndarray, shape (K, n_x, n_w) or None
        Bbar : ndarray, shape (K, n_x, n_u) or None
            (the ``lin_aware`` objective's LQR gains depend on ``B_t``; None: zero)

        Returns
        -------
        xbar : ndarray, shape (K, n_x)
            Contribution to ``dJ/dx_t`` for ``t = 0..K-1``.
        ubar : ndarray, shape (K, n_u)

        Raises
        ------
        NotImplementedError
            Always here: a model whose ``A`` or ``G`` depend on ``(x, u)`` must implement it
            (a zero default would give silently wrong gradients); models with constant
            Jacobians return zeros.
        """
        raise NotImplementedError(
            f"{type(self).__name__}.jacobian_vjp: the planner's gradients need it "
            "(return zeros only if A and G do not depend on x and u)")

    def max_step(self, control_bound: float) -> float:
        """Largest position change in one step when ``||u|| <= control_bound``."""
        raise NotImplementedError

    def straight_line_controls(
        self, x0: np.ndarray, goal: np.ndarray, K: int, control_bound: Optional[float] = None
    ) -> np.ndarray:
        """Return an initial guess of controls driving the position to ``goal`` in ``K`` steps."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_x={self.n_x}, n_u={self.n_u})"


class SingleIntegrator(_BatchedModel):
    """Single integrator ``x_{t+1} = x_t + u_t + w_t`` (paper eq. example system).

    Parameters
    ----------
    n : int, optional
        State dimension (``n >= 2``; the first two components are the
        position).  Default 2 as in the paper.

    Notes
    -----
    ``A = B = G = I_n`` everywhere, so :meth:`jacobian_vjp` is zero and
    :meth:`state_vjp` is a reverse cumulative sum.
    """

    name = "single_integrator"
    constant_jacobians = True
    identity_dynamics = True

    def __init__(self, n: int = 2):
        if int(n) != n or n < 2:
            raise ProblemError.for_field("n", n, "single integrator needs an integer n >= 2")
        self.n_x = self.n_u = self.n_w = int(n)
        self._eye = np.eye(self.n_x)
        #: Part of a step this model covers (:meth:`partial`); 1 for the paper's model.
        self.fraction = 1.0

    def f(self, x, u, w=None):
        """Return ``x + fraction * u`` (plus ``w``; ``fraction`` is 1 except in :meth:`partial`)."""
        u = np.asarray(u, dtype=float)
        out = np.asarray(x, dtype=float) + (u if self.fraction == 1.0 else self.fraction * u)
        return out if w is None else out + np.asarray(w, dtype=float)

    def partial(self, fraction):
        """Return the single integrator over ``fraction`` of a step: ``x + fraction * u``."""
        model = SingleIntegrator(self.n_x)
        model.fraction = _check_fraction(fraction)
        model.identity_dynamics = model.fraction == 1.0
        return model

    def step_duration(self, control_rate):
        """Return ``1 / control_rate``: the single integrator has no time unit of its own."""
        control_rate = float(control_rate)
        if not np.isfinite(control_rate) or control_rate <= 0:
            raise ProblemError.for_field("control_rate", control_rate, "must be finite and > 0")
        return 1.0 / control_rate

    def A(self, x, u):
        """Return ``A_t = I_n``."""
        return self._eye.copy()

    def B(self, x, u):
        """Return ``B_t = fraction * I_n`` (``I_n`` for a whole step)."""
        return self.fraction * self._eye

    def G(self, x, u):
        """Return ``G_t = I_n``."""
        return self._eye.copy()

    def rollout(self, x0, U):
        """Return ``X[0] = x0``, ``X[t+1] = X[t] + U[t]`` (a cumulative sum), shape ``(K+1, n)``."""
        U = np.asarray(U, dtype=float) * self.fraction
        X = np.empty((U.shape[0] + 1, self.n_x))
        X[0] = x0
        np.cumsum(U, axis=0, out=X[1:])
        X[1:] += X[0]
        return X

    def jacobians(self, X, U):
        """Return ``A_t = G_t = I_n``, ``B_t = fraction I_n`` for ``t = 0..K-1``, ``(K, n, n)``."""
        K = U.shape[0]
        eye = np.broadcast_to(self._eye, (K, self.n_x, self.n_x))
        if self.fraction != 1.0:
            return eye, eye * self.fraction, eye
        return eye, eye, eye

    def jacobian_vjp(self, X, U, Abar, Gbar, Bbar=None):
        """Return zeros: the Jacobians do not depend on ``x_t`` or ``u_t``."""
        # A = G = I do not depend on (x, u)
        K = np.asarray(U).shape[0]
        return np.zeros((K, self.n_x)), np.zeros((K, self.n_u))

    def state_vjp(self, A, B, xbar):
        """Return ``dJ/du_t = sum_{s > t} xbar[s]`` (reverse cumulative sum), shape ``(K, n)``."""
        # lam_{t+1} = sum_{s >= t+1} xbar_s ;  ubar_t = fraction lam_{t+1}
        return self.fraction * np.cumsum(xbar[:0:-1], axis=0)[::-1]

    def max_step(self, control_bound):
        """Return ``fraction * control_bound``: one step moves the position by ``u_t``."""
        return float(control_bound) * self.fraction

    def straight_line_controls(self, x0, goal, K, control_bound=None):
        """Return ``K`` equal steps from ``x0`` to ``goal`` in the position (other components 0).

        ``control_bound`` is not needed: the steps are as short as the horizon allows.
        """
        x0 = np.asarray(x0, dtype=float)
        U = np.zeros((K, self.n_u))
        U[:, :2] = (np.asarray(goal, dtype=float)[:2] - x0[:2]) / K
        return U


class Unicycle(_BatchedModel):
    """Unicycle with additive noise; state ``(x, y, theta)``, control ``(v, omega)``.

    Parameters
    ----------
    dt : float, optional
        Time step in seconds (default 1.0).

    Notes
    -----
    ``theta`` is not wrapped (keeps ``f`` smooth for the optimizer).  The
    control bound ``||u||_2 <= r_u`` of Problems 2/3 applies to ``(v, omega)``
    jointly, so one step moves the position at most ``r_u * dt``.
    """

    name = "unicycle"
    n_x = 3
    n_u = 2
    n_w = 3
    heading_index = 2

    def __init__(self, dt: float = 1.0):
        if not np.isfinite(dt) or dt <= 0:
            raise ProblemError.for_field("dt", dt, "unicycle time step must be finite and > 0")
        self.dt = float(dt)

    def f(self, x, u, w=None):
        """Return the next pose: drive ``u[0] dt`` on the heading, turn by ``u[1] dt`` (+ ``w``).

        ``x`` (..., 3) and ``u`` (..., 2) may carry leading (run) axes.
        """
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        dt = self.dt
        out = np.stack(
            [
                x[..., 0] + u[..., 0] * np.cos(x[..., 2]) * dt,
                x[..., 1] + u[..., 0] * np.sin(x[..., 2]) * dt,
                x[..., 2] + u[..., 1] * dt,
            ],
            axis=-1,
        )
        return out if w is None else out + np.asarray(w, dtype=float)

    def A(self, x, u):
        """Return ``A_t = df/dx`` at ``(x, u)``."""
        c, s, dt = np.cos(x[2]), np.sin(x[2]), self.dt
        return np.array([[1.0, 0.0, -u[0] * s * dt], [0.0, 1.0, u[0] * c * dt], [0.0, 0.0, 1.0]])

    def B(self, x, u):
        """Return ``B_t = df/du`` at ``(x, u)``."""
        c, s, dt = np.cos(x[2]), np.sin(x[2]), self.dt
        return np.array([[c * dt, 0.0], [s * dt, 0.0], [0.0, dt]])

    def G(self, x, u):
        """Return ``G_t = I_3`` (additive process noise)."""
        return np.eye(3)

    def rollout(self, x0, U):
        """Return the nominal trajectory from ``x0`` under ``U``, shape ``(K+1, 3)``."""
        U = np.asarray(U, dtype=float)
        K = U.shape[0]
        X = np.empty((K + 1, 3))
        X[0] = x0
        # heading is a cumulative sum; positions follow from it
        X[1:, 2] = X[0, 2] + np.cumsum(U[:, 1]) * self.dt
        th = X[:-1, 2]
        X[1:, 0] = X[0, 0] + np.cumsum(U[:, 0] * np.cos(th)) * self.dt
        X[1:, 1] = X[0, 1] + np.cumsum(U[:, 0] * np.sin(th)) * self.dt
        return X

    def jacobians(self, X, U):
        """Return ``A_t, B_t, G_t`` for ``t = 0..K-1`` in closed form, batched over ``t``."""
        K = U.shape[0]
        th = X[:K, 2]
        c, s, dt, v = np.cos(th), np.sin(th), self.dt, U[:, 0]
        A = np.zeros((K, 3, 3))
        A[:, 0, 0] = A[:, 1, 1] = A[:, 2, 2] = 1.0
        A[:, 0, 2] = -v * s * dt
        A[:, 1, 2] = v * c * dt
        B = np.zeros((K, 3, 2))
        B[:, 0, 0] = c * dt
        B[:, 1, 0] = s * dt
        B[:, 2, 1] = dt
        G = np.broadcast_to(np.eye(3), (K, 3, 3))
        return A, B, G

    def jacobian_vjp(self, X, U, Abar, Gbar, Bbar=None):
        """Return the gradient of ``sum_t <Abar_t, A_t> + <Bbar_t, B_t>`` in ``x_t``, ``u_t``.

        ``G = I`` is constant (``Gbar`` is not needed); ``Abar`` or ``Bbar`` may be None (zero).
        """
        K = U.shape[0]
        th = X[:K, 2]
        c, s, dt, v = np.cos(th), np.sin(th), self.dt, U[:, 0]
        xbar = np.zeros((K, 3))
        ubar = np.zeros((K, 2))
        if Abar is not None:
            a02, a12 = Abar[:, 0, 2], Abar[:, 1, 2]
            # d/dtheta of (-v s dt, v c dt) = (-v c dt, -v s dt)
            xbar[:, 2] = (-a02 * c - a12 * s) * v * dt
            # d/dv of (-v s dt, v c dt) = (-s dt, c dt)
            ubar[:, 0] = (-a02 * s + a12 * c) * dt
        if Bbar is not None:
            # d/dtheta of (c dt, s dt) = (-s dt, c dt)
            xbar[:, 2] += (-Bbar[:, 0, 0] * s + Bbar[:, 1, 0] * c) * dt
        return xbar, ubar

    def max_step(self, control_bound):
        """Return ``control_bound * dt``: the position moves at most ``|v| dt`` per step."""
        return float(control_bound) * self.dt

    def partial(self, fraction):
        """Return the unicycle over ``fraction`` of a step: time step ``dt * fraction``."""
        return Unicycle(self.dt * _check_fraction(fraction))

    def step_duration(self, control_rate):
        """Return ``dt`` [s] (the control rate of a timed execution must be ``1 / dt``)."""
        return self.dt

    def straight_line_controls(self, x0, goal, K, control_bound=None):
        """Turn on the spot toward the goal, then drive straight at a constant speed.

        The turn ``wrap(bearing - theta0)`` takes the fewest steps ``n`` with
        ``|omega| = |turn| / (n dt) <= 0.9 r_u`` (one step when ``control_bound`` is None, as
        before issue 17), at ``v = 0``; steps ``n..K-1`` drive ``v = d / ((K - n) dt)``. For
        ``K = 1`` (or when the turn would leave no step to drive) the steps drive along the
        current heading. The drive may still exceed ``r_u`` (the goal is then too far for the
        horizon); the optimizer starts from the guess anyway.
        """
        x0 = np.asarray(x0, dtype=float)
        delta = np.asarray(goal, dtype=float)[:2] - x0[:2]
        d = float(np.hypot(*delta))
        U = np.zeros((K, 2))
        if K == 1 or d < 1e-12:
            U[:, 0] = d / (K * self.dt)
            return U
        turn = np.arctan2(delta[1], delta[0]) - x0[2]
        turn = (turn + np.pi) % (2.0 * np.pi) - np.pi
        n = 1
        if control_bound is not None and abs(turn) > 0.0:
            n = max(1, int(np.ceil(abs(turn) / (0.9 * float(control_bound) * self.dt) - 1e-12)))
            if n >= K:
                n = K - 1
        U[:n, 1] = turn / (n * self.dt)
        U[n:, 0] = d / ((K - n) * self.dt)
        return U
        turn = np.arctan2(delta[1], delta[0]) - x0[2]
        turn = (turn + np.pi) % (2.0 * np.pi) - np.pi
        U[0, 1] = turn / self.dt
        U[1:, 0] = d / ((K - 1) * self.dt)
        return U


def make_motion_model(name: str, **params) -> MotionModel:
    """Build a motion model by registry name.

    Parameters
    ----------
    name : {"single_integrator", "unicycle"}
    **params
        Model parameters (``n`` for the single integrator, ``dt`` for the
        unicycle).

    Returns
    -------
    MotionModel

    Raises
    ------
    ProblemError
        Unknown name or bad parameter.
    """
    try:
        if name == "single_integrator":
            return SingleIntegrator(**params)
        if name == "unicycle":
            return Unicycle(**params)
    except TypeError as exc:
        raise ProblemError.for_field("motion_params", params,
                                     f"invalid for {name}: {exc}") from None
    raise ProblemError.for_field(
        "motion_model", name, f"unknown motion model; expected one of {MOTION_MODELS}"
    )
