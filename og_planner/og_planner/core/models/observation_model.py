"""Landmark observation models ``z_t = h(x_t) + M nu_t`` with analytic Jacobians.

Paper Section III (eq. example system equations) uses a scalar measurement of
one information source; Section V uses several sources with ``z in R``.  We
stack one measurement per landmark, ``n_z = L``, with independent noise::

    range          h_i(x) = ||p - l_i||            H_i = (p - l_i)^T / r_i
    range_squared  h_i(x) = 1/2 ||p - l_i||^2      H_i = (p - l_i)^T
    bearing        h_i(x) = atan2(p_y - l_iy, p_x - l_ix)
                                                    H_i = (-(p_y - l_iy), p_x - l_ix) / r_i^2

where ``p = x[:2]`` is the planar position (other state components have zero
Jacobian columns).  ``M = I_L`` and ``R = diag(sigma_nu + c * r_i^2)`` with the
optional distance coefficient ``c >= 0`` (``c = 0`` reproduces the paper's
``Sigma_nu = sigma_nu I``).

Behaviour at ``r = 0`` (state on a landmark, ``r < 1e-9``): the range and bearing
Jacobians are undefined and :class:`~og_planner.core.models.errors.ObservationSingularityError`
is raised naming the landmark id and the state.  The range-squared Jacobian
``H_i = p - l_i`` is defined there (a zero row: no information) and no error
is raised.  The measurement itself is a different matter (the sensor's, not the
estimator's): ``h`` is defined at ``r = 0`` for range (0) and range-squared (0), so a
sensor on a landmark measures; the bearing of a landmark one sits on is undefined
(:meth:`ObservationModel.check_measurable` raises, with ``what = "measurement"``).

The batched method :meth:`ObservationModel.derivatives` also returns the
Hessians of each ``h_i`` and the gradient of ``R_ii``, which the planner's
adjoint gradients need.
"""

from __future__ import annotations

from typing import Optional, Sequence, Tuple

import numpy as np

from og_planner.core.models.errors import ObservationSingularityError, ProblemError

__all__ = ["ObservationModel", "make_observation_model", "OBSERVATION_KINDS", "SINGULAR_DISTANCE"]

OBSERVATION_KINDS = ("range", "range_squared", "bearing")

#: Distance below which a state is considered to sit on a landmark.
SINGULAR_DISTANCE = 1e-9


class ObservationModel:
    """Stacked landmark observations (one per landmark).

    Parameters
    ----------
    kind : {"range", "range_squared", "bearing"}
    landmarks : array_like, shape (L, 2)
    variance : float
        Measurement-noise variance ``sigma_nu > 0`` (the paper's ``Sigma_nu``),
        the same for every landmark.
    landmark_ids : array_like of int, shape (L,), optional
        Identifiers (default ``0..L-1``); used in error messages and by nodes.
    distance_coeff : float, optional
        ``c >= 0`` in ``R_ii = sigma_nu + c r_i^2`` (default 0).

    Attributes
    ----------
    n_z : int
        Number of stacked measurements ``L``.
    """

    def __init__(
        self,
        kind: str,
        landmarks: np.ndarray,
        variance: float,
        landmark_ids: Optional[Sequence[int]] = None,
        distance_coeff: float = 0.0,
    ):
        if kind not in OBSERVATION_KINDS:
            raise ProblemError.for_field(
                "observation_model", kind,
                f"unknown observation kind; expected one of {OBSERVATION_KINDS}"
            )
        lm = np.asarray(landmarks, dtype=float)
        if lm.ndim != 2 or lm.shape[1] != 2 or lm.shape[0] < 1:
            raise ProblemError.for_field("landmarks", landmarks, "need an (L, 2) array with L >= 1")
        if not np.all(np.isfinite(lm)):
            raise ProblemError.for_field("landmarks", landmarks, "must be finite")
        variance = float(variance)
        if not np.isfinite(variance) or variance <= 0:
            raise ProblemError.for_field("measurement_noise", variance,
                                         "variance must be finite and > 0")
        distance_coeff = float(distance_coeff)
        if not np.isfinite(distance_coeff) or distance_coeff < 0:
            raise ProblemError.for_field("distance_coeff", distance_coeff,
                                         "must be finite and >= 0")
        if landmark_ids is None:
            ids = np.arange(lm.shape[0])
        else:
            ids = np.asarray(landmark_ids)
            ok = ids.shape == (lm.shape[0],) and (
                ids.dtype.kind in "iu"
                or (ids.dtype.kind == "f" and np.all(np.isfinite(ids))
                    and np.all(ids == np.round(ids)))
            )
            if not ok:
                raise ProblemError.for_field(
                    "landmark_ids", landmark_ids, f"need {lm.shape[0]} integers (one per landmark)"
                )
            if np.unique(ids).size != ids.size:
                raise ProblemError.for_field("landmark_ids", landmark_ids, "ids must be unique")
        self.kind = kind
        self.landmarks = lm
        self.landmark_ids = ids.astype(int)
        self.variance = variance
        self.distance_coeff = distance_coeff
        self.n_z = lm.shape[0]

    # -- helpers -----------------------------------------------------------------
    def _offsets(self, P: np.ndarray, X: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Offsets ``d = p - l`` (T, L, 2), ``r^2`` and ``r`` (T, L); checks singularity."""
        d = P[:, None, :] - self.landmarks[None, :, :]
        r2 = np.einsum("tli,tli->tl", d, d)
        r = np.sqrt(r2)
        if self.kind != "range_squared":
            bad = r < SINGULAR_DISTANCE
            if bad.any():
                t, i = np.argwhere(bad)[0]
                raise ObservationSingularityError(self.landmark_ids[i], X[t], self.kind, r[t, i])
        return d, r2, r

    @staticmethod
    def _positions(X: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        X = np.asarray(X, dtype=float)
        X2 = np.atleast_2d(X)
        return X2, X2[:, :2]

    def _first_order(self, X: np.ndarray) -> Tuple[np.ndarray, np.ndarray, tuple]:
        """``H`` (T, L, 2), the diagonal of ``R`` (T, L) and the offsets ``(d, r^2, r)``."""
        X2, P = self._positions(X)
        d, r2, r = self._offsets(P, X2)
        return self._H_from(d, r2, r), self.variance + self.distance_coeff * r2, (d, r2, r)

    # -- per-state protocol ---------------------------------------------------
    def h(self, x: np.ndarray) -> np.ndarray:
        """Noise-free measurement ``h(x)``, shape ``(L,)``.

        Never raises: range and range-squared are 0 at ``r = 0``; the bearing there
        returns ``atan2(0, 0) = 0``, a convention, not a measurement (see
        :meth:`check_measurable`).
        """
        x = np.asarray(x, dtype=float)
        d = x[:2][None, :] - self.landmarks
        if self.kind == "range":
            return np.hypot(d[:, 0], d[:, 1])
        if self.kind == "range_squared":
            return 0.5 * np.einsum("li,li->l", d, d)
        return np.arctan2(d[:, 1], d[:, 0])

    def check_measurable(self, x: np.ndarray) -> None:
        """Raise when ``h(x)`` is not a measurement: a bearing from a landmark's own position.

        Range and range-squared are defined everywhere (0 on the landmark); only the bearing
        of a landmark at ``r < 1e-9`` is undefined.

        Raises
        ------
        ObservationSingularityError
            ``bearing`` with the position on a landmark (``what = "measurement"``).
        """
        if self.kind != "bearing":
            return
        x = np.asarray(x, dtype=float)
        d = x[:2][None, :] - self.landmarks
        r = np.hypot(d[:, 0], d[:, 1])
        bad = np.flatnonzero(r < SINGULAR_DISTANCE)
        if bad.size:
            i = int(bad[0])
            raise ObservationSingularityError(self.landmark_ids[i], x, self.kind, float(r[i]),
                                              what="measurement")

    def H(self, x: np.ndarray) -> np.ndarray:
        """Measurement Jacobian ``dh/dx``, shape ``(L, n_x)`` (nonzero only in ``x[:2]``).

        Raises
        ------
        ObservationSingularityError
            ``range``/``bearing`` with the position on a landmark.
        """
        x = np.asarray(x, dtype=float)
        out = np.zeros((self.n_z, x.shape[0]))
        out[:, :2] = self.jacobians(x[None, :])[0][0]
        return out

    def M(self, x: np.ndarray) -> np.ndarray:
        """Noise Jacobian ``dh/dnu = I_L``."""
        return np.eye(self.n_z)

    def R(self, x: np.ndarray) -> np.ndarray:
        """Measurement-noise covariance ``diag(sigma_nu + c r_i^2)``, shape ``(L, L)``."""
        x = np.asarray(x, dtype=float)
        d = x[:2][None, :] - self.landmarks
        return np.diag(self.variance + self.distance_coeff * np.einsum("li,li->l", d, d))

    # -- batched ---------------------------------------------------------------
    def values(self, X: np.ndarray) -> np.ndarray:
        """Noise-free measurements ``h`` of many states, shape ``(N, L)`` (as :meth:`h`).

        Parameters
        ----------
        X : ndarray, shape (N, n_x)
        """
        return self._values_from(np.asarray(X, dtype=float)[:, None, :2] - self.landmarks[None])

    def _values_from(self, d: np.ndarray) -> np.ndarray:
        """``h`` from the offsets ``d = p - l`` (N, L, 2)."""
        if self.kind == "range":
            return np.hypot(d[..., 0], d[..., 1])
        if self.kind == "range_squared":
            return 0.5 * np.einsum("nli,nli->nl", d, d)
        return np.arctan2(d[..., 1], d[..., 0])

    def measurable(self, X: np.ndarray) -> np.ndarray:
        """Per state: is ``h`` a measurement there (:meth:`check_measurable`), shape ``(N,)``."""
        X = np.asarray(X, dtype=float)
        if self.kind != "bearing":
            return np.ones(X.shape[0], dtype=bool)
        d = X[:, None, :2] - self.landmarks[None, :, :]
        return ~np.any(np.hypot(d[..., 0], d[..., 1]) < SINGULAR_DISTANCE, axis=1)

    def linearize(self, X: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``h``, ``H``, ``R`` of many states at once, without raising (the batched filter's).

        Parameters
        ----------
        X : ndarray, shape (N, n_x)

        Returns
        -------
        h : ndarray, shape (N, L)
            :meth:`values`.
        H : ndarray, shape (N, L, n_x)
            :meth:`H` at each state (NaN rows where it is undefined).
        R : ndarray, shape (N, L)
            The diagonal of :meth:`R`.
        defined : ndarray of bool, shape (N,)
            False where :meth:`H` would raise (range or bearing within ``1e-9`` of a landmark).
        """
        X = np.asarray(X, dtype=float)
        d = X[:, None, :2] - self.landmarks[None, :, :]
        r2 = np.einsum("nli,nli->nl", d, d)
        r = np.sqrt(r2)
        defined = (np.ones(X.shape[0], dtype=bool) if self.kind == "range_squared"
                   else ~np.any(r < SINGULAR_DISTANCE, axis=1))
        H = np.zeros((X.shape[0], self.n_z, X.shape[1]))
        with np.errstate(divide="ignore", invalid="ignore"):
            H[:, :, :2] = self._H_from(d, r2, r)
        return self._values_from(d), H, self.variance + self.distance_coeff * r2, defined

    def jacobians(self, X: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Position Jacobians and noise variances for many states.

        Parameters
        ----------
        X : ndarray, shape (T, n_x)
            States, one a row (a single state of shape ``(n_x,)`` is one row); the
            position is the first two components.

        Returns
        -------
        H : ndarray, shape (T, L, 2)
            ``dh_i/dp`` at each state.
        R : ndarray, shape (T, L)
            Diagonal of ``R`` at each state.
        """
        H, R, _ = self._first_order(X)
        return H, R

    def _H_from(self, d, r2, r):
        if self.kind == "range":
            return d / r[..., None]
        if self.kind == "range_squared":
            return d.copy()
        H = np.empty_like(d)
        H[..., 0] = -d[..., 1] / r2
        H[..., 1] = d[..., 0] / r2
        return H

    def derivatives(
        self, X: np.ndarray, with_offsets: bool = False
    ) -> Tuple[np.ndarray, ...]:
        """First and second derivatives for the adjoint gradients.

        Parameters
        ----------
        X : ndarray, shape (T, n_x)
            States, as in :meth:`jacobians`.

        Returns
        -------
        H : ndarray, shape (T, L, 2)
            ``dh_i/dp``.
        Hess : ndarray, shape (T, L, 2, 2)
            ``d^2 h_i / dp^2``: range ``(I - d d^T / r^2) / r``,
            range-squared ``I``, bearing
            ``[[2 dx dy, dy^2 - dx^2], [dy^2 - dx^2, -2 dx dy]] / r^4``.
        R : ndarray, shape (T, L)
            ``R_ii``.
        dR : ndarray, shape (T, L, 2)
            ``dR_ii/dp = 2 c d``.
        offsets : tuple, optional
            ``(d, r^2, r)`` when ``with_offsets`` (reusable by :meth:`third_contracted`).
        """
        H, R, (d, r2, r) = self._first_order(X)
        T, L = r.shape
        if self.kind == "range":
            inv_r = 1.0 / r
            Hess = -np.einsum("tli,tlj->tlij", H, H) * inv_r[..., None, None]
            Hess[..., 0, 0] += inv_r
            Hess[..., 1, 1] += inv_r
        elif self.kind == "range_squared":
            Hess = np.broadcast_to(np.eye(2), (T, L, 2, 2))
        else:
            inv_r4 = 1.0 / (r2 * r2)
            dx, dy = d[..., 0], d[..., 1]
            Hess = np.empty((T, L, 2, 2))
            Hess[..., 0, 0] = 2.0 * dx * dy * inv_r4
            Hess[..., 1, 1] = -Hess[..., 0, 0]
            Hess[..., 0, 1] = Hess[..., 1, 0] = (dy * dy - dx * dx) * inv_r4
        dR = 2.0 * self.distance_coeff * d
        if with_offsets:
            return H, Hess, R, dR, (d, r2, r)
        return H, Hess, R, dR

    def third_derivatives(self, X: np.ndarray) -> np.ndarray:
        """Third derivatives ``d^3 h_i / dp_a dp_b dp_c`` (used by exact Hessians).

        Range: ``-(delta_ab n_c + delta_ac n_b + delta_bc n_a) / r^2 + 3 n_a n_b n_c / r^2``
        with ``n = d / r``; range-squared: 0; bearing: ``Im(2 i^m / z^3)`` with
        ``z = d_x + i d_y`` and ``m`` the number of ``y`` derivatives.

        Parameters
        ----------
        X : ndarray, shape (T, n_x)

        Returns
        -------
        ndarray, shape (T, L, 2, 2, 2)
        """
        X2, P = self._positions(X)
        d, r2, r = self._offsets(P, X2)
        T, L = r.shape
        if self.kind == "range_squared":
            return np.zeros((T, L, 2, 2, 2))
        if self.kind == "range":
            nrm = d / r[..., None]
            inv_r2 = (1.0 / r2)[..., None, None, None]
            eye = np.eye(2)
            sym = (
                np.einsum("ab,tlc->tlabc", eye, nrm)
                + np.einsum("ac,tlb->tlabc", eye, nrm)
                + np.einsum("bc,tla->tlabc", eye, nrm)
            )
            return (3.0 * np.einsum("tla,tlb,tlc->tlabc", nrm, nrm, nrm) - sym) * inv_r2
        z = d[..., 0] + 1j * d[..., 1]
        iz3 = 2.0 / z**3
        out = np.empty((T, L, 2, 2, 2))
        vals = [np.imag(iz3), np.imag(1j * iz3), np.imag(-iz3), np.imag(-1j * iz3)]  # m = 0..3
        for a in range(2):
            for b in range(2):
                for c in range(2):
                    out[..., a, b, c] = vals[a + b + c]
        return out

    def third_contracted(self, X: np.ndarray, v: np.ndarray,
                         offsets: Optional[tuple] = None) -> np.ndarray:
        """``sum_a v_a d^3 h_i / dp_a dp_j dp_k`` without forming the full tensor.

        Parameters
        ----------
        X : ndarray, shape (T, n_x)
        v : ndarray, shape (T, L, 2)
        offsets : tuple, optional
            ``(d, r^2, r)`` from :meth:`derivatives` at the same ``X``.

        Returns
        -------
        ndarray, shape (T, L, 2, 2)
            Equals ``einsum("tla,tlajk->tljk", v, third_derivatives(X))``.
        """
        X2, P = self._positions(X)
        T, L = X2.shape[0], self.n_z
        if self.kind == "range_squared":
            return np.zeros((T, L, 2, 2))
        d, r2, r = self._offsets(P, X2) if offsets is None else offsets
        if self.kind == "range":
            nrm = d / r[..., None]
            nv = np.einsum("tla,tla->tl", nrm, v)
            out = (3.0 * nv)[..., None, None] * (nrm[..., :, None] * nrm[..., None, :])
            out -= nrm[..., :, None] * v[..., None, :] + v[..., :, None] * nrm[..., None, :]
            out[..., 0, 0] -= nv
            out[..., 1, 1] -= nv
            return out / r2[..., None, None]
        z = d[..., 0] + 1j * d[..., 1]
        iz3 = 2.0 / z**3
        vals = (iz3.imag, iz3.real, -iz3.imag, -iz3.real)  # Im(2 i^m / z^3), m = 0..3
        vx, vy = v[..., 0], v[..., 1]
        out = np.empty((T, L, 2, 2))
        out[..., 0, 0] = vx * vals[0] + vy * vals[1]
        out[..., 0, 1] = out[..., 1, 0] = vx * vals[1] + vy * vals[2]
        out[..., 1, 1] = vx * vals[2] + vy * vals[3]
        return out

    def __repr__(self) -> str:
        """Show the kind, the number of landmarks and the noise parameters."""
        return (
            f"ObservationModel(kind={self.kind!r}, L={self.n_z}, variance={self.variance}, "
            f"distance_coeff={self.distance_coeff})"
        )


def make_observation_model(
    kind: str,
    landmarks: np.ndarray,
    variance: float,
    landmark_ids: Optional[Sequence[int]] = None,
    distance_coeff: float = 0.0,
) -> ObservationModel:
    """Build an :class:`ObservationModel` (see its parameters).

    Raises
    ------
    ProblemError
        Unknown ``kind``, bad landmarks, non-positive variance, ...
    """
    return ObservationModel(kind, landmarks, variance, landmark_ids, distance_coeff)
