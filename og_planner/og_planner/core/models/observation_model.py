"""Landmark observation models ``z_t = h(x_t) + M nu_t`` with analytic Jacobians.

Paper Section III (eq. example system equations) uses a scalar measurement of
one information source; Section V uses several sources with ``z in R``.  We
stack one measurement per landmark and kind (a *row*), with independent noise::

    range          h_i(x) = ||p - l_i||            H_i = (p - l_i)^T / r_i
    range_squared  h_i(x) = 1/2 ||p - l_i||^2      H_i = (p - l_i)^T
    bearing        h_i(x) = atan2(p_y - l_iy, p_x - l_ix)          (no heading)
                   h_i(x) = wrap(atan2(l_iy - p_y, l_ix - p_x) - theta)   (a heading)
                                                    H_i = (-(p_y - l_iy), p_x - l_ix) / r_i^2

where ``p = x[:2]`` is the planar position.  ``observation_model`` names the rows: one kind
for every landmark (``range``, ``range_squared``, ``bearing``: ``n_z = L``) or
``range_bearing``, a range and a bearing of every landmark (rows ``0..L-1`` the ranges,
``L..2L-1`` the bearings: ``n_z = 2L``).  A bearing is relative to the robot's heading when
the motion model has one (the unicycle's ``theta = x[heading_index]``): the direction of the
landmark seen from the robot, as a real bearing sensor reports it, wrapped to ``[-pi, pi)``;
then ``dh_i/dtheta = -1`` (:attr:`ObservationModel.heading_jacobian`) and every higher
derivative involving the heading vanishes.  Without a heading (the single integrator) it is
the paper's map-frame direction of the robot seen from the landmark.  The two differ by
``pi - theta``, so their position derivatives are the same.

Noise: ``M = I`` and ``R = diag(R_ii)`` with::

    R_ii = sigma_kind + c r_i^2 + H_i Sigma_l H_i^T

``sigma_kind`` the variance of the row's kind (``measurement_noise``; ``bearing_noise`` for
the bearing rows of ``range_bearing``), ``c >= 0`` the distance coefficient (``c = 0``
reproduces the paper's ``Sigma_nu = sigma_nu I``) and ``Sigma_l`` the covariance of the
landmark's true position around its mapped one (``landmark_covariances``; zero: known
exactly).  The last term is the beacon's position error seen through the row to first order
(``dh/dl = -dh/dp``), the same in planning and filtering.  R stays diagonal because a
landmark measured by range and bearing must have an isotropic covariance ``s I``: its range
and bearing rows see ``Sigma_l`` along ``d / r`` and across it, so the cross term
``H_range Sigma_l H_bearing^T = s (d / r) . (-d_y, d_x) / r^2 = 0``; an anisotropic one is
refused.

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

__all__ = ["ObservationModel", "make_observation_model", "wrap_angle", "OBSERVATION_KINDS",
           "ROW_KINDS", "SINGULAR_DISTANCE"]

#: Observation models (``observation_model``): one kind for every landmark, or range + bearing.
OBSERVATION_KINDS = ("range", "range_squared", "bearing", "range_bearing")

#: Kinds of a single measurement row (``RangeMeasurement.kinds``).
ROW_KINDS = ("range", "range_squared", "bearing")

#: Distance below which a state is considered to sit on a landmark.
SINGULAR_DISTANCE = 1e-9

#: Relative tolerance of "isotropic" for the covariance of a landmark measured two ways.
_ISOTROPY_RTOL = 1e-9


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to ``[-pi, pi)``: ``(a + pi) mod 2 pi - pi``, elementwise [rad]."""
    return np.mod(np.asarray(a, dtype=float) + np.pi, 2.0 * np.pi) - np.pi


class ObservationModel:
    """Stacked landmark observations (one row per landmark and kind).

    Parameters
    ----------
    kind : {"range", "range_squared", "bearing", "range_bearing"}
        The problem's ``observation_model`` (see the module docstring for the rows).
    landmarks : array_like, shape (L, 2)
    variance : float
        Measurement-noise variance ``sigma_nu > 0`` (the paper's ``Sigma_nu``) of the range,
        range-squared and bearing rows; for ``range_bearing`` of its range rows.
    landmark_ids : array_like of int, shape (L,), optional
        Identifiers (default ``0..L-1``); used in error messages and by nodes.
    distance_coeff : float, optional
        ``c >= 0`` in ``R_ii = sigma + c r_i^2`` (default 0).
    bearing_variance : float, optional
        Variance of the bearing rows of ``range_bearing`` [rad^2] (required there, > 0).
    landmark_covariances : array_like, shape (L, 2, 2), optional
        Covariance of each landmark's true position (symmetric PSD; None or zeros: known).
    heading_index : int, optional
        State index of the robot's heading (the unicycle's 2); None: no heading.

    Attributes
    ----------
    n_z : int
        Number of stacked rows.
    row_kinds : ndarray of str, shape (n_z,)
    row_landmarks : ndarray of int, shape (n_z,)
        Index into ``landmarks`` of each row.
    angular : ndarray of bool, shape (n_z,)
        Bearing rows (their innovations are wrapped to ``[-pi, pi)``).
    heading_jacobian : ndarray, shape (n_z,)
        The constant ``dh_i/dtheta``: -1 on bearing rows with a heading, else 0.
    has_noise_gradient : bool
        ``R`` depends on the state (``c != 0`` or landmark covariances given).
    """

    def __init__(
        self,
        kind: str,
        landmarks: np.ndarray,
        variance: float,
        landmark_ids: Optional[Sequence[int]] = None,
        distance_coeff: float = 0.0,
        bearing_variance: Optional[float] = None,
        landmark_covariances: Optional[np.ndarray] = None,
        heading_index: Optional[int] = None,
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
        L = lm.shape[0]
        variance = _positive_variance("measurement_noise", variance)
        distance_coeff = float(distance_coeff)
        if not np.isfinite(distance_coeff) or distance_coeff < 0:
            raise ProblemError.for_field("distance_coeff", distance_coeff,
                                         "must be finite and >= 0")
        if landmark_ids is None:
            ids = np.arange(L)
        else:
            ids = np.asarray(landmark_ids)
            ok = ids.shape == (L,) and (
                ids.dtype.kind in "iu"
                or (ids.dtype.kind == "f" and np.all(np.isfinite(ids))
                    and np.all(ids == np.round(ids)))
            )
            if not ok:
                raise ProblemError.for_field(
                    "landmark_ids", landmark_ids, f"need {L} integers (one per landmark)"
                )
            if np.unique(ids).size != ids.size:
                raise ProblemError.for_field("landmark_ids", landmark_ids, "ids must be unique")
        if kind == "range_bearing":
            if bearing_variance is None:
                raise ProblemError.for_field("bearing_noise", bearing_variance,
                                             "range_bearing needs the bearing rows' variance")
            bearing_variance = _positive_variance("bearing_noise", bearing_variance)
            row_kinds = np.array(["range"] * L + ["bearing"] * L)
            row_landmarks = np.concatenate([np.arange(L), np.arange(L)])
            row_variance = np.concatenate([np.full(L, variance), np.full(L, bearing_variance)])
        else:
            row_kinds = np.array([kind] * L)
            row_landmarks = np.arange(L)
            row_variance = np.full(L, variance)
        cov = None
        if landmark_covariances is not None:
            cov = np.asarray(landmark_covariances, dtype=float)
            if cov.shape != (L, 2, 2) or not np.all(np.isfinite(cov)):
                raise ProblemError.for_field("landmark_covariances", landmark_covariances,
                                             f"need {L} finite 2 x 2 covariances")
            for i in range(L):
                c = cov[i]
                scale = max(1.0, float(np.abs(c).max()))
                if abs(c[0, 1] - c[1, 0]) > 1e-9 * scale or np.linalg.eigvalsh(
                        0.5 * (c + c.T)).min() < -1e-9 * scale:
                    raise ProblemError.for_field(f"landmark_covariances[{i}]", c.tolist(),
                                                 "must be symmetric positive semidefinite")
                if kind == "range_bearing" and (
                        abs(c[0, 1]) > _ISOTROPY_RTOL * scale
                        or abs(c[0, 0] - c[1, 1]) > _ISOTROPY_RTOL * scale):
                    raise ProblemError.for_field(
                        f"landmark_covariances[{i}]", c.tolist(),
                        "a landmark measured by range and bearing needs an isotropic "
                        "covariance s I (an anisotropic one correlates its range and bearing "
                        "errors, and R would not be diagonal)")
            cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
            if not np.any(cov):
                cov = None
        if heading_index is not None and (int(heading_index) != heading_index
                                          or heading_index < 2):
            raise ProblemError.for_field("heading_index", heading_index,
                                         "must be a state index >= 2 (after the position)")
        self.kind = kind
        self.landmarks = lm
        self.landmark_ids = ids.astype(int)
        self.variance = variance
        self.bearing_variance = bearing_variance if kind == "range_bearing" else None
        self.distance_coeff = distance_coeff
        self.landmark_covariances = cov
        self.heading_index = None if heading_index is None else int(heading_index)
        self.row_kinds = row_kinds
        self.row_landmarks = row_landmarks
        self.n_z = row_kinds.size
        self.angular = row_kinds == "bearing"
        self.heading_jacobian = (-self.angular.astype(float) if self.heading_index is not None
                                 else np.zeros(self.n_z))
        self.has_noise_gradient = distance_coeff != 0.0 or cov is not None
        self._row_variance = row_variance
        self._row_lm = lm[row_landmarks]
        self._row_cov = None if cov is None else cov[row_landmarks]
        self._range = row_kinds == "range"
        self._squared = row_kinds == "range_squared"
        self._single = None if kind == "range_bearing" else kind
        # rows whose Jacobian is undefined on the landmark
        self._singular_rows = ~self._squared

    # -- helpers -----------------------------------------------------------------
    def _offsets(self, P: np.ndarray, X: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Offsets ``d = p - l`` (T, n_z, 2), ``r^2`` and ``r`` (T, n_z); checks singularity."""
        d = P[:, None, :] - self._row_lm[None, :, :]
        r2 = np.einsum("tli,tli->tl", d, d)
        r = np.sqrt(r2)
        bad = (r < SINGULAR_DISTANCE) & self._singular_rows
        if bad.any():
            t, i = np.argwhere(bad)[0]
            raise ObservationSingularityError(self.landmark_ids[self.row_landmarks[i]], X[t],
                                              self.row_kinds[i], r[t, i])
        return d, r2, r

    @staticmethod
    def _positions(X: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        X = np.asarray(X, dtype=float)
        X2 = np.atleast_2d(X)
        return X2, X2[:, :2]

    def _noise(self, d: np.ndarray, r2: np.ndarray, Hpos: np.ndarray) -> np.ndarray:
        """Diagonal of ``R`` (T, n_z) from the offsets and the position Jacobians."""
        R = self._row_variance + self.distance_coeff * r2
        if self._row_cov is not None:
            R = R + np.einsum("tli,lij,tlj->tl", Hpos, self._row_cov, Hpos)
        return R

    def _first_order(self, X: np.ndarray) -> Tuple[np.ndarray, np.ndarray, tuple]:
        """``H`` (T, n_z, 2), the diagonal of ``R`` (T, n_z) and the offsets ``(d, r^2, r)``."""
        X2, P = self._positions(X)
        d, r2, r = self._offsets(P, X2)
        H = self._H_from(d, r2, r)
        return H, self._noise(d, r2, H), (d, r2, r)

    def _full(self, Hpos: np.ndarray, n_x: int) -> np.ndarray:
        """Full-state Jacobians (T, n_z, n_x) from the position ones and the heading column."""
        H = np.zeros(Hpos.shape[:-1] + (n_x,))
        H[..., :2] = Hpos
        if self.heading_index is not None:
            H[..., self.heading_index] = self.heading_jacobian
        return H

    # -- per-state protocol ---------------------------------------------------
    def h(self, x: np.ndarray) -> np.ndarray:
        """Noise-free measurement ``h(x)``, shape ``(n_z,)``.

        Never raises: range and range-squared are 0 at ``r = 0``; the bearing there
        returns ``atan2(0, 0)`` (minus the heading), a convention, not a measurement (see
        :meth:`check_measurable`).
        """
        x = np.asarray(x, dtype=float)
        return self._values_from(x[:2][None, None, :] - self._row_lm[None], x[None])[0]

    def check_measurable(self, x: np.ndarray) -> None:
        """Raise when ``h(x)`` is not a measurement: a bearing from a landmark's own position.

        Range and range-squared are defined everywhere (0 on the landmark); only the bearing
        of a landmark at ``r < 1e-9`` is undefined.

        Raises
        ------
        ObservationSingularityError
            A bearing row with the position on its landmark (``what = "measurement"``).
        """
        if not self.angular.any():
            return
        x = np.asarray(x, dtype=float)
        d = x[:2][None, :] - self._row_lm
        r = np.hypot(d[:, 0], d[:, 1])
        bad = np.flatnonzero((r < SINGULAR_DISTANCE) & self.angular)
        if bad.size:
            i = int(bad[0])
            raise ObservationSingularityError(self.landmark_ids[self.row_landmarks[i]], x,
                                              "bearing", float(r[i]), what="measurement")

    def H(self, x: np.ndarray) -> np.ndarray:
        """Measurement Jacobian ``dh/dx``, shape ``(n_z, n_x)`` (position and heading columns).

        Raises
        ------
        ObservationSingularityError
            A range/bearing row with the position on its landmark.
        """
        x = np.asarray(x, dtype=float)
        return self._full(self.jacobians(x[None, :])[0][0], x.shape[0])

    def M(self, x: np.ndarray) -> np.ndarray:
        """Noise Jacobian ``dh/dnu = I_{n_z}``."""
        return np.eye(self.n_z)

    def R(self, x: np.ndarray) -> np.ndarray:
        """Measurement-noise covariance ``diag(R_ii)``, shape ``(n_z, n_z)``.

        Raises
        ------
        ObservationSingularityError
            Only with landmark covariances (their term needs ``H``) on a landmark.
        """
        x = np.asarray(x, dtype=float)
        if self._row_cov is not None:
            return np.diag(self.jacobians(x[None, :])[1][0])
        d = x[:2][None, :] - self._row_lm
        return np.diag(self._row_variance + self.distance_coeff * np.einsum("li,li->l", d, d))

    # -- batched ---------------------------------------------------------------
    def values(self, X: np.ndarray) -> np.ndarray:
        """Noise-free measurements ``h`` of many states, shape ``(N, n_z)`` (as :meth:`h`).

        Parameters
        ----------
        X : ndarray, shape (N, n_x)
        """
        X = np.asarray(X, dtype=float)
        return self._values_from(X[:, None, :2] - self._row_lm[None], X)

    def _values_from(self, d: np.ndarray, X: np.ndarray) -> np.ndarray:
        """``h`` from the offsets ``d = p - l`` (N, n_z, 2) and the states ``X`` (N, n_x)."""
        if self._single == "range":
            return np.hypot(d[..., 0], d[..., 1])
        if self._single == "range_squared":
            return 0.5 * np.einsum("nli,nli->nl", d, d)
        if self.heading_index is None:
            bearing = np.arctan2(d[..., 1], d[..., 0])
        else:
            bearing = wrap_angle(np.arctan2(-d[..., 1], -d[..., 0])
                                 - X[:, self.heading_index][:, None])
        if self._single == "bearing":
            return bearing
        return np.where(self.angular, bearing, np.hypot(d[..., 0], d[..., 1]))

    def residual(self, z: np.ndarray, h: np.ndarray, rows: Optional[np.ndarray] = None
                 ) -> np.ndarray:
        """Innovation ``z - h`` of the given rows, bearings wrapped to ``[-pi, pi)``.

        Parameters
        ----------
        z, h : ndarray, shape (..., d)
            Measured and predicted values of rows ``rows`` (default all, model order).
        rows : ndarray of int, shape (d,), optional
        """
        nu = np.asarray(z, dtype=float) - np.asarray(h, dtype=float)
        angular = self.angular if rows is None else self.angular[np.asarray(rows, dtype=int)]
        if angular.any():
            nu = np.where(angular, wrap_angle(nu), nu)
        return nu

    def measurable(self, X: np.ndarray) -> np.ndarray:
        """Per state: is ``h`` a measurement there (:meth:`check_measurable`), shape ``(N,)``."""
        X = np.asarray(X, dtype=float)
        if not self.angular.any():
            return np.ones(X.shape[0], dtype=bool)
        d = X[:, None, :2] - self._row_lm[None, :, :]
        near = np.hypot(d[..., 0], d[..., 1]) < SINGULAR_DISTANCE
        return ~np.any(near & self.angular, axis=1)

    def linearize(self, X: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``h``, ``H``, ``R`` of many states at once, without raising (the batched filter's).

        Parameters
        ----------
        X : ndarray, shape (N, n_x)

        Returns
        -------
        h : ndarray, shape (N, n_z)
            :meth:`values`.
        H : ndarray, shape (N, n_z, n_x)
            :meth:`H` at each state (NaN rows where it is undefined).
        R : ndarray, shape (N, n_z)
            The diagonal of :meth:`R`.
        defined : ndarray of bool, shape (N,)
            False where :meth:`H` would raise (range or bearing within ``1e-9`` of a landmark).
        """
        X = np.asarray(X, dtype=float)
        d = X[:, None, :2] - self._row_lm[None, :, :]
        r2 = np.einsum("nli,nli->nl", d, d)
        r = np.sqrt(r2)
        defined = ~np.any((r < SINGULAR_DISTANCE) & self._singular_rows, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            Hpos = self._H_from(d, r2, r)
            R = self._noise(d, r2, Hpos)
        return self._values_from(d, X), self._full(Hpos, X.shape[1]), R, defined

    def jacobians(self, X: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Position Jacobians and noise variances for many states.

        Parameters
        ----------
        X : ndarray, shape (T, n_x)
            States, one a row (a single state of shape ``(n_x,)`` is one row); the
            position is the first two components.

        Returns
        -------
        H : ndarray, shape (T, n_z, 2)
            ``dh_i/dp`` at each state (the heading column is :attr:`heading_jacobian`).
        R : ndarray, shape (T, n_z)
            Diagonal of ``R`` at each state.
        """
        H, R, _ = self._first_order(X)
        return H, R

    def _H_from(self, d, r2, r):
        if self._single == "range":
            return d / r[..., None]
        if self._single == "range_squared":
            return d.copy()
        H = np.empty_like(d)
        H[..., 0] = -d[..., 1] / r2
        H[..., 1] = d[..., 0] / r2
        if self._single == "bearing":
            return H
        return np.where(self.angular[:, None], H, d / r[..., None])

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
        H : ndarray, shape (T, n_z, 2)
            ``dh_i/dp``.
        Hess : ndarray, shape (T, n_z, 2, 2)
            ``d^2 h_i / dp^2``: range ``(I - d d^T / r^2) / r``,
            range-squared ``I``, bearing
            ``[[2 dx dy, dy^2 - dx^2], [dy^2 - dx^2, -2 dx dy]] / r^4``.
        R : ndarray, shape (T, n_z)
            ``R_ii``.
        dR : ndarray, shape (T, n_z, 2)
            ``dR_ii/dp = 2 c d + 2 Hess_i Sigma_l H_i^T``.
        offsets : tuple, optional
            ``(d, r^2, r)`` when ``with_offsets`` (reusable by :meth:`third_contracted`).
        """
        H, R, (d, r2, r) = self._first_order(X)
        T, L = r.shape
        if self._single == "range_squared":
            Hess = np.broadcast_to(np.eye(2), (T, L, 2, 2))
        else:
            Hess = np.empty((T, L, 2, 2))
            if self._range.any():
                inv_r = 1.0 / r
                Hr = -np.einsum("tli,tlj->tlij", H, H) * inv_r[..., None, None]
                Hr[..., 0, 0] += inv_r
                Hr[..., 1, 1] += inv_r
                Hess[:] = Hr
            if self.angular.any():
                inv_r4 = 1.0 / (r2 * r2)
                dx, dy = d[..., 0], d[..., 1]
                Hb = np.empty((T, L, 2, 2))
                Hb[..., 0, 0] = 2.0 * dx * dy * inv_r4
                Hb[..., 1, 1] = -Hb[..., 0, 0]
                Hb[..., 0, 1] = Hb[..., 1, 0] = (dy * dy - dx * dx) * inv_r4
                Hess = np.where(self.angular[:, None, None], Hb, Hess)
        dR = 2.0 * self.distance_coeff * d
        if self._row_cov is not None:
            dR = dR + 2.0 * np.einsum("tlij,ljk,tlk->tli", Hess, self._row_cov, H)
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
        ndarray, shape (T, n_z, 2, 2, 2)
        """
        X2, P = self._positions(X)
        d, r2, r = self._offsets(P, X2)
        T, L = r.shape
        out = np.zeros((T, L, 2, 2, 2))
        if self._range.any():
            nrm = d / r[..., None]
            inv_r2 = (1.0 / r2)[..., None, None, None]
            eye = np.eye(2)
            sym = (
                np.einsum("ab,tlc->tlabc", eye, nrm)
                + np.einsum("ac,tlb->tlabc", eye, nrm)
                + np.einsum("bc,tla->tlabc", eye, nrm)
            )
            rng = (3.0 * np.einsum("tla,tlb,tlc->tlabc", nrm, nrm, nrm) - sym) * inv_r2
            out = np.where(self._range[:, None, None, None], rng, out)
        if self.angular.any():
            z = d[..., 0] + 1j * d[..., 1]
            iz3 = 2.0 / z**3
            brg = np.empty((T, L, 2, 2, 2))
            vals = [np.imag(iz3), np.imag(1j * iz3), np.imag(-iz3), np.imag(-1j * iz3)]
            for a in range(2):
                for b in range(2):
                    for c in range(2):
                        brg[..., a, b, c] = vals[a + b + c]
            out = np.where(self.angular[:, None, None, None], brg, out)
        return out

    def third_contracted(self, X: np.ndarray, v: np.ndarray,
                         offsets: Optional[tuple] = None) -> np.ndarray:
        """``sum_a v_a d^3 h_i / dp_a dp_j dp_k`` without forming the full tensor.

        Parameters
        ----------
        X : ndarray, shape (T, n_x)
        v : ndarray, shape (T, n_z, 2)
        offsets : tuple, optional
            ``(d, r^2, r)`` from :meth:`derivatives` at the same ``X``.

        Returns
        -------
        ndarray, shape (T, n_z, 2, 2)
            Equals ``einsum("tla,tlajk->tljk", v, third_derivatives(X))``.
        """
        X2, P = self._positions(X)
        T, L = X2.shape[0], self.n_z
        if self._single == "range_squared":
            return np.zeros((T, L, 2, 2))
        d, r2, r = self._offsets(P, X2) if offsets is None else offsets
        out = np.zeros((T, L, 2, 2))
        if self._range.any():
            nrm = d / r[..., None]
            nv = np.einsum("tla,tla->tl", nrm, v)
            rng = (3.0 * nv)[..., None, None] * (nrm[..., :, None] * nrm[..., None, :])
            rng -= nrm[..., :, None] * v[..., None, :] + v[..., :, None] * nrm[..., None, :]
            rng[..., 0, 0] -= nv
            rng[..., 1, 1] -= nv
            rng /= r2[..., None, None]
            if self._single == "range":
                return rng
            out = np.where(self._range[:, None, None], rng, out)
        if self.angular.any():
            z = d[..., 0] + 1j * d[..., 1]
            iz3 = 2.0 / z**3
            vals = (iz3.imag, iz3.real, -iz3.imag, -iz3.real)  # Im(2 i^m / z^3), m = 0..3
            vx, vy = v[..., 0], v[..., 1]
            brg = np.empty((T, L, 2, 2))
            brg[..., 0, 0] = vx * vals[0] + vy * vals[1]
            brg[..., 0, 1] = brg[..., 1, 0] = vx * vals[1] + vy * vals[2]
            brg[..., 1, 1] = vx * vals[2] + vy * vals[3]
            if self._single == "bearing":
                return brg
            out = np.where(self.angular[:, None, None], brg, out)
        return out

    def __repr__(self) -> str:
        """Show the kind, the number of landmarks and rows and the noise parameters."""
        return (
            f"ObservationModel(kind={self.kind!r}, L={self.landmarks.shape[0]}, n_z={self.n_z}, "
            f"variance={self.variance}, bearing_variance={self.bearing_variance}, "
            f"distance_coeff={self.distance_coeff}, heading_index={self.heading_index}, "
            f"landmark_covariances={'given' if self.landmark_covariances is not None else None})"
        )


def _positive_variance(name: str, value) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ProblemError.for_field(name, value, "variance must be finite and > 0")
    return value


def make_observation_model(
    kind: str,
    landmarks: np.ndarray,
    variance: float,
    landmark_ids: Optional[Sequence[int]] = None,
    distance_coeff: float = 0.0,
    bearing_variance: Optional[float] = None,
    landmark_covariances: Optional[np.ndarray] = None,
    heading_index: Optional[int] = None,
) -> ObservationModel:
    """Build an :class:`ObservationModel` (see its parameters).

    Raises
    ------
    ProblemError
        Unknown ``kind``, bad landmarks, non-positive variance, ...
    """
    return ObservationModel(kind, landmarks, variance, landmark_ids, distance_coeff,
                            bearing_variance, landmark_covariances, heading_index)
