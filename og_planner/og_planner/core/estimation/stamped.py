"""Fusion by stamp: the EKF of a timed execution, with a history for late measurements.

In timed mode (docs/ISSUE17 "Timed mode") the robot's measurements and the motion inputs
carry their own stamps (seconds on the node's clock) at their own rates. :class:`StampedFusion`
keeps one belief ``(x, P)`` with a stamp and processes stamped *events* in stamp order:

* an **input** (the commanded control, or with ``motion_input: odometry`` the measured
  twist as a control with its covariance ``Sigma_u``) is held from its stamp on;
* a **measurement** ``(rows, z)`` predicts the belief to its stamp and updates it (the
  :class:`~og_planner.core.estimation.ekf.BeliefEKF`'s update: EKF, IEKF or SLR, the gate);
* a **predict** event moves the belief to its stamp (the caller's commit point).

The prediction over a duration ``tau`` is done in pieces of at most one step of the
plan (``step_duration`` s), each a fraction ``f = tau_i / step_duration`` of a step with the
input held (:meth:`MotionModel.partial <og_planner.core.models.motion_model.MotionModel.partial>`)::

    x^- = f_f(x, u)
    P^- = A_f P A_f^T + G_f (f Sigma_w) G_f^T + B_f Sigma_u B_f^T     A_f, B_f, G_f at (x, u)

(a Wiener process noise scaled by the fraction; ``Sigma_u = 0`` for commands). A whole
step (``f = 1``) is exactly the lockstep :meth:`BeliefBatch.predict
<og_planner.core.estimation.ekf.BeliefBatch.predict>`, so whole-step, in-order fusion
reproduces the lockstep filter.

Late data as robot_localization's ``smooth_lagged_data`` / ``history_length`` do it (its
``ros_filter``: a history of filter states, ``revertTo`` the last state before a late
measurement, re-queue and replay the later ones; our own code): every processed event
keeps the belief after it, for ``history_length`` s before the newest stamp. An event
stamped before the newest one but inside the history rewinds to the belief before its
stamp, is inserted, and every later event is replayed; the result is the belief in-order
processing would have given. An event older than ``history_length`` s before the newest
stamp (or before the start) is **refused** and counted (:attr:`StampedFusion.counts`).

Rows of a measurement by (landmark id, kind): :func:`stamped_rows`. No rclpy import here.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.estimation.ekf import BeliefEKF, MeasurementError, UpdateOutcome
from og_planner.core.models.checks import finite_vector
from og_planner.core.models.errors import ProblemError

__all__ = ["FusionResult", "StampedFusion", "stamped_rows", "MOTION_INPUTS"]

#: Sources of the motion input of a timed execution: the commanded controls, or the
#: robot's measured (odometry) twist.
MOTION_INPUTS = ("commands", "odometry")

#: Fractions of a step closer than this to a whole step are a whole step (float stamps).
_FRACTION_TOLERANCE = 1e-9

_INPUT, _MEASUREMENT, _PREDICT = "input", "measurement", "predict"


@dataclass
class FusionResult:
    """What :meth:`StampedFusion.fuse` (or :meth:`~StampedFusion.set_input`) did.

    Attributes
    ----------
    accepted : bool
        False when the event was refused (older than the history).
    outcome : UpdateOutcome or None
        The measurement update (None for an input or a refused event).
    late : bool
        The event was older than the newest one: the history was rewound and replayed.
    replayed : int
        Events processed again after it (0 in order).
    reason : str
        Why it was refused (empty otherwise).
    """

    accepted: bool
    outcome: Optional[UpdateOutcome] = None
    late: bool = False
    replayed: int = 0
    reason: str = ""


@dataclass
class _State:
    stamp: float
    x: np.ndarray
    P: np.ndarray
    u: np.ndarray
    u_cov: Optional[np.ndarray]


@dataclass
class _Event:
    stamp: float
    seq: int
    kind: str
    payload: Tuple[Any, ...]
    after: Optional[_State] = None
    outcome: Optional[UpdateOutcome] = None

    @property
    def key(self) -> Tuple[float, int]:
        return (self.stamp, self.seq)


@dataclass
class _Counts:
    fused: int = 0
    late: int = 0
    refused: int = 0
    replayed: int = 0
    inputs: int = 0
    refused_inputs: int = 0

    def as_dict(self) -> Dict[str, int]:
        return dict(self.__dict__)


def _fractions(tau: float, step_duration: float) -> List[float]:
    """Split ``tau`` s into fractions of a step, each in ``(0, 1]`` (whole steps first)."""
    n = tau / step_duration
    out: List[float] = []
    while n > 1.0 + _FRACTION_TOLERANCE:
        out.append(1.0)
        n -= 1.0
    if abs(n - 1.0) <= _FRACTION_TOLERANCE:
        out.append(1.0)
    elif n > _FRACTION_TOLERANCE:
        out.append(n)
    return out


class StampedFusion:
    """The belief of a timed execution, fused by stamp with a history (module docstring).

    Parameters
    ----------
    ekf : BeliefEKF
        Its models, process noise, update (filter, gate) and measurement checks; its own
        belief is the start belief (at ``stamp``) and is used as scratch space afterwards.
    stamp : float
        The stamp of the start belief [s].
    step_duration : float
        Seconds of one step of the plan (:meth:`MotionModel.step_duration`); inputs are
        controls per step.
    history_length : float, optional
        Seconds of history kept for late events (default 1.0; 0: none, every late event is
        refused).
    control : array_like, optional
        The input in effect at ``stamp`` (default zeros).

    Raises
    ------
    ProblemError
        A non-finite stamp, a non-positive step duration or a negative history length.
    """

    def __init__(self, ekf: BeliefEKF, stamp: float, step_duration: float,
                 history_length: float = 1.0, control: Optional[Sequence[float]] = None
                 ) -> None:
        checks = (("stamp", stamp, "must be finite", lambda v: True),
                  ("step_duration", step_duration, "must be finite and > 0", lambda v: v > 0),
                  ("history_length", history_length, "must be finite and >= 0",
                   lambda v: v >= 0))
        for name, value, what, ok in checks:
            v = float(value)
            if not (math.isfinite(v) and ok(v)):
                raise ProblemError.for_field(name, value, what)
        self.ekf = ekf
        self.motion, self.observation = ekf.motion, ekf.observation
        self.process_noise = np.asarray(ekf.process_noise, dtype=float)
        self.step_duration = float(step_duration)
        self.history_length = float(history_length)
        u0 = (np.zeros(self.motion.n_u) if control is None else
              finite_vector("control", control, self.motion.n_u))
        self._base = _State(float(stamp), ekf.x, ekf.P, u0, None)
        self.start_stamp = float(stamp)
        self._events: List[_Event] = []
        self._seq = 0
        self._counts = _Counts()
        self._partials: Dict[float, Any] = {}

    # -- state ---------------------------------------------------------------------
    @property
    def _latest(self) -> _State:
        return self._events[-1].after if self._events else self._base

    @property
    def stamp(self) -> float:
        """The stamp of the belief (the newest event's, or the start)."""
        return self._latest.stamp

    @property
    def x(self) -> np.ndarray:
        """The belief's mean at :attr:`stamp` (a copy)."""
        return self._latest.x.copy()

    @property
    def P(self) -> np.ndarray:
        """The belief's covariance at :attr:`stamp` (a copy)."""
        return self._latest.P.copy()

    @property
    def control(self) -> np.ndarray:
        """The input in effect at :attr:`stamp` (a copy)."""
        return self._latest.u.copy()

    @property
    def counts(self) -> Dict[str, int]:
        """Return the counters (a copy).

        ``fused`` (measurements in order), ``late`` (fused by a rewind), ``refused``
        (measurements older than the history), ``replayed`` (events processed again),
        ``inputs``, ``refused_inputs``.
        """
        return self._counts.as_dict()

    @property
    def oldest_accepted(self) -> float:
        """The oldest stamp an event may have now: ``max(start, newest - history_length)``."""
        return max(self.start_stamp, self.stamp - self.history_length)

    # -- prediction ----------------------------------------------------------------
    def _model(self, fraction: float) -> Any:
        if fraction == 1.0:
            return self.motion
        model = self._partials.get(fraction)
        if model is None:
            if len(self._partials) > 256:
                self._partials.clear()
            model = self._partials[fraction] = self.motion.partial(fraction)
        return model

    def _predict(self, state: _State, stamp: float) -> _State:
        """``state`` predicted to ``stamp`` (>= its stamp) with its input held."""
        x, P, u = state.x, state.P, state.u
        for fraction in _fractions(stamp - state.stamp, self.step_duration):
            m = self._model(fraction)
            Sw = self.process_noise if fraction == 1.0 else fraction * self.process_noise
            if m.identity_dynamics and state.u_cov is None:  # A = G = I (BeliefBatch.predict)
                P = P + Sw
            else:
                A, B, G = m.jacobians(x[None], u[None])
                A, B, G = A[0], B[0], G[0]
                Q = G @ Sw @ G.T
                if state.u_cov is not None:
                    Q = Q + B @ state.u_cov @ B.T
                P = A @ P @ A.T + Q
            x = np.asarray(m.f(x[None], u[None]), dtype=float)[0]
            P = 0.5 * (P + P.T)
        return _State(max(stamp, state.stamp), x, P, u, state.u_cov)

    def belief_at(self, stamp: float) -> Tuple[np.ndarray, np.ndarray]:
        """``(x, P)`` predicted to ``stamp`` with the input in effect, not committed.

        A stamp before :attr:`stamp` gives the current belief (no smoothing backwards).
        """
        s = self._predict(self._latest, float(stamp))
        return s.x.copy(), s.P.copy()

    # -- events --------------------------------------------------------------------
    def _apply(self, event: _Event, before: _State) -> None:
        state = self._predict(before, event.stamp)
        event.outcome = None
        if event.kind == _INPUT:
            u, cov = event.payload
            state = _State(state.stamp, state.x, state.P, u, cov)
        elif event.kind == _MEASUREMENT:
            rows, z = event.payload
            batch = self.ekf.batch
            batch.x, batch.P = state.x[None].copy(), state.P[None].copy()
            batch.x_prior, batch.P_prior = batch.x.copy(), batch.P.copy()
            event.outcome = self.ekf.update(z, rows)
            state = _State(state.stamp, batch.x[0].copy(), batch.P[0].copy(), state.u,
                           state.u_cov)
        event.after = state

    def _insert(self, event: _Event) -> FusionResult:
        """Process ``event`` in stamp order (rewinding and replaying when it is late)."""
        if event.stamp < self.oldest_accepted:
            return FusionResult(False, reason=(
                f"stamp {event.stamp:.9f} s is older than the history (oldest accepted "
                f"{self.oldest_accepted:.9f} s: history_length = {self.history_length:g} s "
                f"before the newest stamp {self.stamp:.9f} s)"))
        keys = [e.key for e in self._events]
        i = bisect.bisect_right(keys, event.key)
        late = i < len(self._events)
        self._events.insert(i, event)
        for j in range(i, len(self._events)):
            self._apply(self._events[j], self._events[j - 1].after if j else self._base)
        replayed = len(self._events) - 1 - i
        self._counts.replayed += replayed
        self._prune()
        return FusionResult(True, event.outcome, late, replayed)

    def _prune(self) -> None:
        """Forget the events older than ``history_length`` s before the newest stamp."""
        oldest = self.stamp - self.history_length
        k = 0
        while k < len(self._events) - 1 and self._events[k].stamp < oldest:
            k += 1
        if k:
            self._base = self._events[k - 1].after
            del self._events[:k]

    def _event(self, stamp: float, kind: str, payload: Tuple[Any, ...]) -> _Event:
        stamp = float(stamp)
        if not math.isfinite(stamp):
            raise ProblemError.for_field("stamp", stamp, "must be finite")
        self._seq += 1
        return _Event(stamp, self._seq, kind, payload)

    def set_input(self, stamp: float, u: Sequence[float],
                  covariance: Optional[np.ndarray] = None) -> FusionResult:
        """Hold the input ``u`` (a control per step) from ``stamp`` on.

        Parameters
        ----------
        stamp : float
        u : array_like, shape (n_u,)
            The commanded control, or the measured twist as a control per step.
        covariance : array_like, shape (n_u, n_u), optional
            ``Sigma_u`` of a measured input (added through ``B``); None for a command.

        Returns
        -------
        FusionResult
            Refused when older than the history (counted in ``refused_inputs``).
        """
        u = finite_vector("u", u, self.motion.n_u, f"for {self.motion.name}")
        cov = None
        if covariance is not None:
            cov = np.asarray(covariance, dtype=float)
            if cov.shape != (self.motion.n_u, self.motion.n_u) or not np.all(np.isfinite(cov)):
                raise ProblemError.for_field("covariance", cov.shape,
                                             f"need finite ({self.motion.n_u}, "
                                             f"{self.motion.n_u})")
            cov = 0.5 * (cov + cov.T)
        result = self._insert(self._event(stamp, _INPUT, (u, cov)))
        if result.accepted:
            self._counts.inputs += 1
        else:
            self._counts.refused_inputs += 1
        return result

    def predict_to(self, stamp: float) -> FusionResult:
        """Commit the belief's prediction to ``stamp`` (an event: replays keep it)."""
        return self._insert(self._event(stamp, _PREDICT, ()))

    def fuse(self, stamp: float, rows: Sequence[int], z: Sequence[float]) -> FusionResult:
        """Predict to ``stamp`` and update with the values ``z`` of the model ``rows``.

        Parameters
        ----------
        stamp : float
            The measurement's stamp (the time of the sample) [s].
        rows, z : array_like
            As :func:`stamped_rows` / :meth:`BeliefEKF.check_measurement` return them.

        Returns
        -------
        FusionResult
            ``late`` when the history was rewound; refused (``accepted`` False, counted)
            when older than ``history_length`` s before the newest stamp.
        """
        rows = np.asarray(rows, dtype=int).reshape(-1)
        z = np.asarray(z, dtype=float).reshape(-1)
        if z.shape != rows.shape:
            raise MeasurementError.for_field("values", z, f"{z.size} values for {rows.size} rows")
        result = self._insert(self._event(stamp, _MEASUREMENT, (rows, z)))
        if not result.accepted:
            self._counts.refused += 1
        elif result.late:
            self._counts.late += 1
        else:
            self._counts.fused += 1
        return result


def stamped_rows(observation: Any, landmark_ids: Sequence[int], kinds: Sequence[str],
                 model: str) -> np.ndarray:
    """Return the observation-model rows of a measurement's values, by (landmark id, kind).

    Parameters
    ----------
    observation : ObservationModel
        With ``landmark_ids`` and, for a model of several kinds, ``row_kinds`` /
        ``row_landmarks`` (rows of one kind: every row is of ``observation.kind``).
    landmark_ids : sequence of int
        One id per value.
    kinds : sequence of str
        One kind per value (``range``, ``range_squared``, ``bearing``), or empty: every
        value is of ``model``'s kind.
    model : str
        The measurement's model; must be the observation model's kind.

    Returns
    -------
    ndarray of int

    Raises
    ------
    MeasurementError
        Another model, kinds of another length or unknown, duplicate or unknown
        (id, kind) pairs (naming the field).
    """
    if model != observation.kind:
        raise MeasurementError.for_field(
            "model", model, f"the plan's observation model is {observation.kind!r}")
    ids = [int(i) for i in np.asarray(landmark_ids).reshape(-1)]
    kinds = [str(k) for k in kinds]
    if not ids:
        raise MeasurementError.for_field("landmark_ids", ids, "empty: no landmark measured")
    if kinds and len(kinds) != len(ids):
        raise MeasurementError.for_field("kinds", kinds,
                                         f"{len(kinds)} kinds for {len(ids)} landmark_ids")
    model_ids = [int(i) for i in np.asarray(observation.landmark_ids).reshape(-1)]
    row_kinds = getattr(observation, "row_kinds", None)
    row_landmarks = getattr(observation, "row_landmarks", None)
    if row_kinds is None or row_landmarks is None:
        row_kinds = [observation.kind] * len(model_ids)
        row_landmarks = list(range(len(model_ids)))
    table = {(model_ids[int(lm)], str(k)): r
             for r, (lm, k) in enumerate(zip(row_landmarks, row_kinds))}
    default = observation.kind if observation.kind in set(map(str, row_kinds)) else None
    pairs = list(zip(ids, kinds if kinds else [default] * len(ids)))
    if len(set(pairs)) != len(pairs):
        raise MeasurementError.for_field("landmark_ids", ids, "duplicate (id, kind) pairs")
    unknown = [p for p in pairs if p not in table]
    if unknown:
        raise MeasurementError.for_field(
            "landmark_ids", ids,
            f"unknown (id, kind) pairs {unknown}; the plan's rows are {sorted(table)}")
    return np.array([table[p] for p in pairs], dtype=int)
