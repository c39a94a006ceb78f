"""Planning-problem data and validation (paper Problems 2 and 3, Section V).

A :class:`PlanningProblem` holds everything Problems 2 (OG-based) and 3
(T-LQG) need::

    x^p_0 = start_mean,  P^+_0 = Sigma_x0 = initial_covariance,
    ||x^p_K - x_g||_2 <= r_g          (goal, goal_radius)
    ||u^p_t||_2 <= r_u,  t = 0..K-1   (control_bound; the paper's 1 <= t <= K is
                                       an index typo: u_0..u_{K-1} are the variables)
    W^u = control_weight, Sigma_w = process_noise, Sigma_nu = measurement_noise * I_L

:meth:`PlanningProblem.validate` rejects bad input with a
:class:`~og_planner.core.models.errors.ProblemError` naming field and value.

Tolerances (documented, applied relative to the matrix scale
``s = max(1, max|P_ij|)``):

* symmetry: ``max|P - P^T| <= SYMMETRY_TOL * s`` with ``SYMMETRY_TOL = 1e-9``;
* positive semi-definiteness: ``lambda_min(P) >= -PSD_TOL * s`` with
  ``PSD_TOL = 1e-9``.

Input ranges (:meth:`PlanningProblem.validate`, checked before anything is built from
the values, so that nothing that passes can overflow a float64 in the planner, the
messages or the tracker; the nodes' parameters and Plan requests share them):

=====================================  =====================================================
field                                  accepted
=====================================  =====================================================
``horizon`` K                          integer, ``1 <= K <= MAX_HORIZON`` (10000)
``start_mean``, ``goal``               finite, ``|x_i| <= MAX_COORDINATE`` (1e6 m)
``landmarks`` (L x 2)                  ``1 <= L <= MAX_LANDMARKS`` (200), finite,
                                       ``|l_ij| <= MAX_COORDINATE``
``landmark_ids``                       integers in ``[0, MAX_LANDMARK_ID]`` (2**31 - 1: uint32
                                       in the messages, int32 as RViz marker ids), unique,
                                       one per landmark
``initial_covariance``,                finite symmetric PSD, ``max |P_ij| <= MAX_VARIANCE``
``process_noise``, ``control_weight``  (1e6)
``measurement_noise`` sigma_nu         ``MIN_MEASUREMENT_NOISE <= sigma_nu <= MAX_VARIANCE``
                                       (1e-30 .. 1e6; the lower bound keeps ``1 / sigma_nu``
                                       finite)
``distance_coeff`` c                   ``0 <= c <= MAX_VARIANCE``
``bearing_noise``                      ``range_bearing``: like ``measurement_noise``; other
                                       models: 0 (unused) or in that range
``landmark_covariances`` (L x 2 x 2)   None or finite symmetric PSD, ``|.| <= MAX_VARIANCE``;
                                       isotropic (``s I``) for ``range_bearing``
``goal_radius`` r_g                    ``0 < r_g <= MAX_COORDINATE``
``control_bound`` r_u                  ``0 < r_u <= MAX_CONTROL_BOUND`` (1e6)
``initial_controls``                   ``(K, m)``, finite, ``|u_ij| <= MAX_CONTROL_BOUND``
``motion_model``, ``observation_model``  one of the known names
``name``                               a string of at most ``MAX_NAME_LENGTH`` (256) chars
``obstacles``                          at most ``MAX_OBSTACLES`` (500) discs / convex polygons
                                       (:mod:`~og_planner.core.models.obstacles`), the start
                                       mean and the goal centre clear of them by
                                       ``robot_radius``
``robot_radius`` r                     ``0 <= r <= MAX_COORDINATE``
``collision_probability`` delta        ``0 < delta < 0.5``
=====================================  =====================================================

Error messages quote at most a bounded prefix of a bad value
(:func:`~og_planner.core.models.errors.format_value`).

Reachability: the goal is rejected when ``||x_g - x^p_0[:2]|| > K * d_max + r_g``
where ``d_max`` is the largest position change in one step under
``||u|| <= r_u``: ``r_u`` for the single integrator and ``r_u * dt`` for the
unicycle (whose ``||(v, omega)|| <= r_u`` implies ``|v| <= r_u``).  Passing this
necessary test does not guarantee feasibility for the unicycle (it must
also turn); the optimizer then reports ``status = "infeasible"``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import MISSING, dataclass, field
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.models.checks import as_float_array, finite_array
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.motion_model import MOTION_MODELS, MotionModel, make_motion_model
from og_planner.core.models.observation_model import (
    OBSERVATION_KINDS,
    ObservationModel,
    make_observation_model,
)
from og_planner.core.models.obstacles import (
    DEFAULT_COLLISION_PROBABILITY,
    ConvexPolygon,
    Disc,
    Obstacle,
    ObstacleMap,
    obstacle_from_dict,
)

__all__ = [
    "PlanningProblem",
    "straight_line_controls",
    "controls_from_path",
    "SYMMETRY_TOL",
    "PSD_TOL",
    "MAX_HORIZON",
    "MAX_LANDMARKS",
    "MAX_LANDMARK_ID",
    "MAX_COORDINATE",
    "MAX_VARIANCE",
    "MIN_MEASUREMENT_NOISE",
    "MAX_CONTROL_BOUND",
    "MAX_NAME_LENGTH",
    "check_covariance",
    "check_name",
]

SYMMETRY_TOL = 1e-9
PSD_TOL = 1e-9

#: Largest planning horizon K (a K x m initial guess, K + 1 beliefs in a message).
MAX_HORIZON = 10_000
#: Largest number of landmarks L (one measurement per landmark and step).
MAX_LANDMARKS = 200
#: Largest landmark id. Ids are ``uint32`` in og_interfaces_msgs (Landmark,
#: RangeMeasurement) and also the RViz marker ids of the landmarks (``int32``,
#: visualization_msgs/Marker.id), so the common range is ``[0, 2**31 - 1]``.
MAX_LANDMARK_ID = 2**31 - 1
#: Largest magnitude of a position / state component (start, goal, landmarks) [m].
MAX_COORDINATE = 1e6
#: Largest magnitude of a covariance / weight entry, of sigma_nu and of the distance coefficient.
MAX_VARIANCE = 1e6
#: Smallest measurement-noise variance sigma_nu (keeps ``1 / sigma_nu`` and the information finite).
MIN_MEASUREMENT_NOISE = 1e-30
#: Largest control bound r_u and initial-control magnitude.
MAX_CONTROL_BOUND = 1e6
#: Longest name (``name``; the nodes' frame ids use it too).
MAX_NAME_LENGTH = 256

_ARRAY_FIELDS = (
    "start_mean",
    "initial_covariance",
    "goal",
    "control_weight",
    "process_noise",
    "landmarks",
)
_SCALAR_FIELDS = ("goal_radius", "control_bound", "measurement_noise", "distance_coeff",
                  "bearing_noise", "robot_radius", "collision_probability")
_MATRIX_FIELDS = ("initial_covariance", "control_weight", "process_noise")


def _as_float(name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise ProblemError.for_field(name, value, "must be a number, not a boolean")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ProblemError.for_field(name, value, "must be a number") from None
    return out


def check_name(name: str, value: Any, max_length: int = MAX_NAME_LENGTH,
               allow_empty: bool = True) -> str:
    """Return ``value`` if it is a string of at most ``max_length`` characters.

    Parameters
    ----------
    name : str
        Field name for the message.
    value : Any
    max_length : int, optional
        Default :data:`MAX_NAME_LENGTH`.
    allow_empty : bool, optional
        False: a blank string is refused too.

    Raises
    ------
    ProblemError
        Not a string, too long, or blank when ``allow_empty`` is False.
    """
    if not isinstance(value, str):
        raise ProblemError.for_field(name, value, "must be a string")
    if len(value) > max_length:
        raise ProblemError.for_field(
            name, value, f"{len(value)} characters; at most {max_length} allowed")
    if not allow_empty and not value.strip():
        raise ProblemError.for_field(name, value, "must be a non-empty name")
    return value


def _check_magnitude(name: str, arr: np.ndarray, bound: float, what: str = "values") -> None:
    """Finite and ``max |a_i| <= bound`` (the message names the largest magnitude)."""
    if not np.all(np.isfinite(arr)):
        raise ProblemError.for_field(name, arr, f"{what} must be finite (found NaN or inf)")
    if arr.size and float(np.max(np.abs(arr))) > bound:
        raise ProblemError.for_field(
            name, arr, f"{what} must be within +-{bound:g} (largest magnitude "
                       f"{float(np.max(np.abs(arr))):.4g})")


def _check_range(name: str, value: float, low: float, high: float, low_open: bool,
                 sign: str) -> None:
    """``value`` finite and in ``(low, high]`` / ``[low, high]``; ``sign`` e.g. ``"> 0"``."""
    ok = math.isfinite(value) and (value > low if low_open else value >= low) and value <= high
    if not ok:
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}]"
        raise ProblemError.for_field(name, value, f"must be finite and {sign}, in {interval}")


def check_covariance(name: str, P: np.ndarray, n: int, allow_singular: bool = True,
                     max_abs: Optional[float] = None) -> None:
    """Raise :class:`ProblemError` unless ``P`` is a finite symmetric PSD ``(n, n)`` matrix.

    Parameters
    ----------
    name : str
        Field name for the message.
    P : ndarray
    n : int
        Expected dimension.
    allow_singular : bool, optional
        Accept PSD (True, default) or require PD (False).
    max_abs : float, optional
        Largest accepted ``max |P_ij|`` (:data:`MAX_VARIANCE` for problem inputs);
        default: no bound.
    """
    finite_array(name, P, (n, n))
    if max_abs is not None:
        _check_magnitude(name, P, max_abs, "entries")
    scale = max(1.0, float(np.max(np.abs(P))) if P.size else 1.0)
    asym = float(np.max(np.abs(P - P.T))) if P.size else 0.0
    if asym > SYMMETRY_TOL * scale:
        raise ProblemError.for_field(
            name, P, f"not symmetric (max |P - P^T| = {asym:.3g} > {SYMMETRY_TOL:g} * {scale:.3g})"
        )
    lam_min = float(np.linalg.eigvalsh(0.5 * (P + P.T))[0]) if n else 0.0
    if lam_min < -PSD_TOL * scale:
        raise ProblemError.for_field(
            name, P, f"not positive semi-definite (min eigenvalue {lam_min:.3g})"
        )
    if not allow_singular and lam_min <= 0:
        raise ProblemError.for_field(name, P,
                                     f"not positive definite (min eigenvalue {lam_min:.3g})")


@dataclass
class PlanningProblem:
    """One planning request (paper Problems 2/3).

    Parameters
    ----------
    start_mean : ndarray, shape (n_x,)
        ``x^p_0 = E[x_0]`` (paper eq. initial mean).
    initial_covariance : ndarray, shape (n_x, n_x)
        ``Sigma_x0 = P^+_0``.
    goal : ndarray, shape (2,)
        Goal position ``x_g``.
    goal_radius : float
        ``r_g > 0``.
    horizon : int
        ``K >= 1``.
    control_bound : float
        ``r_u > 0``.
    control_weight : ndarray, shape (n_u, n_u)
        ``W^u >= 0`` (the same for every step).
    process_noise : ndarray, shape (n_w, n_w)
        ``Sigma_w``.
    measurement_noise : float
        ``sigma_nu > 0``, a variance; ``Sigma_nu = sigma_nu I_L``.
    motion_model : str
        One of :data:`~og_planner.core.models.motion_model.MOTION_MODELS`.
    observation_model : str
        One of :data:`~og_planner.core.models.observation_model.OBSERVATION_KINDS`.
    landmarks : ndarray, shape (L, 2)
        Landmark positions (the ROS parameter ``landmark_positions``, flat ``x0, y0, ...``).
    landmark_ids : ndarray of int, shape (L,), optional
        Default ``0..L-1``.
    distance_coeff : float, optional
        ``c >= 0`` in ``R_ii = sigma_nu + c r_i^2`` (default 0, the paper's model); the
        ROS parameter and message field ``distance_noise_coeff``.
    bearing_noise : float, optional
        Variance of the bearing rows of ``range_bearing`` [rad^2] (required there); 0 (the
        default) for the other models, where ``measurement_noise`` is every row's variance.
    landmark_covariances : ndarray, shape (L, 2, 2), optional
        Covariance of each landmark's true position around ``landmarks`` (None: known
        exactly); folded into ``R`` (:mod:`~og_planner.core.models.observation_model`). In
        ROS: ``Landmark.covariance`` and the parameter ``landmark_covariances`` (flat, 4 per
        landmark).
    initial_controls : ndarray, shape (K, n_u), optional
        Initial controls for the optimizer; default :func:`straight_line_controls` (see
        :meth:`initial_guess`). In ROS: the planner parameter ``initial_path`` (flat
        ``K x m`` controls) or a request's ``initial_guess``; in a problem file also
        ``initial_waypoints`` (:meth:`from_dict`). See "Names across layers" in
        ``docs/ARCHITECTURE.md``.
    motion_params : dict, optional
        Extra motion-model parameters (``{"dt": 0.5}`` for the unicycle).
    name : str, optional
        Free-form label (scenario name).
    obstacles : sequence of Disc or ConvexPolygon, optional
        Obstacles to keep clear of (default none); problem-file dicts are accepted and
        converted (:func:`~og_planner.core.models.obstacles.obstacle_from_dict`).  Stored as a
        tuple.  See :meth:`obstacle_map`.
    robot_radius : float, optional
        The robot's radius ``r`` [m] (default 0: a point).
    collision_probability : float, optional
        ``delta``, the bound on the per-step collision probability of the planned belief
        (default 0.05).
    """

    start_mean: np.ndarray
    initial_covariance: np.ndarray
    goal: np.ndarray
    goal_radius: float
    horizon: int
    control_bound: float
    control_weight: np.ndarray
    process_noise: np.ndarray
    measurement_noise: float
    motion_model: str
    observation_model: str
    landmarks: np.ndarray
    landmark_ids: Optional[np.ndarray] = None
    distance_coeff: float = 0.0
    bearing_noise: float = 0.0
    landmark_covariances: Optional[np.ndarray] = None
    initial_controls: Optional[np.ndarray] = None
    motion_params: Dict[str, Any] = field(default_factory=dict)
    name: str = ""
    obstacles: Tuple[Obstacle, ...] = ()
    robot_radius: float = 0.0
    collision_probability: float = DEFAULT_COLLISION_PROBABILITY

    def __post_init__(self) -> None:
        """Convert the array and scalar fields to floats; default ``landmark_ids`` to 0..L-1."""
        for name in _ARRAY_FIELDS:
            setattr(self, name, as_float_array(name, getattr(self, name)))
        for name in _SCALAR_FIELDS:
            setattr(self, name, _as_float(name, getattr(self, name)))
        if self.landmark_ids is None:
            self.landmark_ids = np.arange(
                self.landmarks.shape[0] if self.landmarks.ndim == 2 else 0)
        else:
            self.landmark_ids = np.asarray(self.landmark_ids)
        if self.initial_controls is not None:
            self.initial_controls = as_float_array("initial_controls", self.initial_controls)
        if self.landmark_covariances is not None:
            self.landmark_covariances = as_float_array("landmark_covariances",
                                                       self.landmark_covariances)
        if self.motion_params is None:
            self.motion_params = {}
        if self.obstacles is None:
            self.obstacles = ()
        if isinstance(self.obstacles, (str, bytes, Mapping)) or not hasattr(self.obstacles,
                                                                          "__iter__"):
            raise ProblemError.for_field("obstacles", self.obstacles,
                                         "must be a list of obstacles")
        self.obstacles = tuple(
            o if isinstance(o, (Disc, ConvexPolygon)) else obstacle_from_dict(o, f"obstacles[{i}]")
            for i, o in enumerate(self.obstacles))

    # -- models -----------------------------------------------------------------
    def motion(self) -> MotionModel:
        """Build the motion model named by :attr:`motion_model` with :attr:`motion_params`."""
        if self.motion_model not in MOTION_MODELS:
            raise ProblemError.for_field(
                "motion_model", self.motion_model,
                f"unknown motion model; expected one of {MOTION_MODELS}"
            )
        return make_motion_model(self.motion_model, **dict(self.motion_params or {}))

    def observation(self) -> ObservationModel:
        """Build the stacked landmark observation model.

        Bearings are relative to the motion model's heading when it has one.
        """
        return make_observation_model(
            self.observation_model,
            self.landmarks,
            self.measurement_noise,
            self.landmark_ids,
            self.distance_coeff,
            bearing_variance=(self.bearing_noise if self.observation_model == "range_bearing"
                              else None),
            landmark_covariances=self.landmark_covariances,
            heading_index=self.motion().heading_index,
        )

    def obstacle_map(self) -> ObstacleMap:
        """Build the map of :attr:`obstacles`, :attr:`robot_radius`, :attr:`collision_probability`.

        Returns
        -------
        ObstacleMap
            Empty without obstacles.
        """
        return ObstacleMap(self.obstacles, self.robot_radius, self.collision_probability)

    # -- validation ---------------------------------------------------------------
    def validate(self) -> "PlanningProblem":
        """Check every field; return ``self``.

        Raises
        ------
        ProblemError
            The message names the first offending field and (a bounded prefix of)
            its value: bad shapes, non-finite values, non-symmetric / non-PSD
            covariances (tolerances in the module docstring), values outside the
            ranges of the module docstring (``K`` not in ``[1, MAX_HORIZON]``,
            ``r_u <= 0``, ``r_g <= 0``, ``sigma_nu <= 0``, magnitudes above
            ``MAX_COORDINATE`` / ``MAX_VARIANCE`` / ``MAX_CONTROL_BOUND``, more than
            ``MAX_LANDMARKS`` landmarks, ids outside uint32 or repeated), an
            unreachable goal, no landmarks, unknown model names.  The checks run in
            an order that refuses out-of-range sizes before anything is built from
            them.
        """
        if self.motion_model not in MOTION_MODELS:
            raise ProblemError.for_field(
                "motion_model", self.motion_model,
                f"unknown motion model; expected one of {MOTION_MODELS}"
            )
        if self.observation_model not in OBSERVATION_KINDS:
            raise ProblemError.for_field(
                "observation_model",
                self.observation_model,
                f"unknown observation model; expected one of {OBSERVATION_KINDS}",
            )
        K = self.horizon
        if isinstance(K, bool) or not isinstance(K, (int, np.integer)):
            if isinstance(K, float) and K.is_integer():
                self.horizon = K = int(K)
            else:
                raise ProblemError.for_field("horizon", K, "must be an integer K >= 1")
        if not 1 <= K <= MAX_HORIZON:
            raise ProblemError.for_field("horizon", K, f"must be >= 1 and <= {MAX_HORIZON}")
        check_name("name", self.name)
        if self.start_mean.ndim != 1 or self.start_mean.shape[0] < 2:
            raise ProblemError.for_field("start_mean", self.start_mean,
                                         "need a 1-D state vector with n_x >= 2")
        finite_array("start_mean", self.start_mean)
        motion = self.motion()
        if self.start_mean.shape != (motion.n_x,):
            raise ProblemError.for_field(
                "start_mean", self.start_mean,
                f"shape {self.start_mean.shape}, expected ({motion.n_x},) for {motion.name}"
            )
        _check_magnitude("start_mean", self.start_mean, MAX_COORDINATE)
        check_covariance("initial_covariance", self.initial_covariance, motion.n_x,
                         max_abs=MAX_VARIANCE)
        check_covariance("process_noise", self.process_noise, motion.n_w, max_abs=MAX_VARIANCE)
        check_covariance("control_weight", self.control_weight, motion.n_u, max_abs=MAX_VARIANCE)
        finite_array("goal", self.goal, (2,), "(a position x, y)")
        _check_magnitude("goal", self.goal, MAX_COORDINATE)
        _check_range("goal_radius", self.goal_radius, 0.0, MAX_COORDINATE, True, "> 0")
        _check_range("control_bound", self.control_bound, 0.0, MAX_CONTROL_BOUND, True, "> 0")
        _check_range("measurement_noise", self.measurement_noise, MIN_MEASUREMENT_NOISE,
                     MAX_VARIANCE, False, "> 0")
        _check_range("distance_coeff", self.distance_coeff, 0.0, MAX_VARIANCE, False, ">= 0")
        if self.observation_model == "range_bearing" or self.bearing_noise != 0.0:
            _check_range("bearing_noise", self.bearing_noise, MIN_MEASUREMENT_NOISE,
                         MAX_VARIANCE, False, "> 0")
        if self.landmarks.ndim != 2 or self.landmarks.shape[0] == 0 or self.landmarks.shape[1] != 2:
            if self.landmarks.size == 0:
                raise ProblemError.for_field("landmarks", self.landmarks.tolist(),
                                             "no landmarks: need at least one")
            raise ProblemError.for_field("landmarks", self.landmarks, "need an (L, 2) array")
        if self.landmarks.shape[0] > MAX_LANDMARKS:
            raise ProblemError.for_field(
                "landmarks", self.landmarks,
                f"{self.landmarks.shape[0]} landmarks; at most {MAX_LANDMARKS} allowed")
        _check_magnitude("landmarks", self.landmarks, MAX_COORDINATE, "positions")
        self._check_landmark_ids()
        if self.landmark_covariances is not None:
            finite_array("landmark_covariances", self.landmark_covariances,
                         (self.landmarks.shape[0], 2, 2), "(one 2 x 2 covariance per landmark)")
            _check_magnitude("landmark_covariances", self.landmark_covariances, MAX_VARIANCE)
        self.observation()  # the model's own shape/finite/unique/PSD checks
        reach = K * motion.max_step(self.control_bound) + self.goal_radius
        dist = float(np.hypot(*(self.goal - self.start_mean[:2])))
        if dist > reach:
            raise ProblemError.for_field(
                "goal",
                self.goal,
                f"unreachable: distance {dist:.4g} from start_mean[:2] exceeds "
                f"K * step + r_g = {K} * {motion.max_step(self.control_bound):.4g} + "
                f"{self.goal_radius:.4g} = {reach:.4g}",
            )
        if self.initial_controls is not None:
            finite_array("initial_controls", self.initial_controls, (K, motion.n_u))
            _check_magnitude("initial_controls", self.initial_controls, MAX_CONTROL_BOUND)
        if not isinstance(self.motion_params, Mapping):
            raise ProblemError.for_field("motion_params", self.motion_params, "must be a mapping")
        self._check_obstacles()
        return self

    def _check_obstacles(self) -> None:
        """Check that the start mean and the goal centre are clear of every obstacle."""
        omap = self.obstacle_map()
        if omap.empty:
            return
        for name, point in (("start_mean", self.start_mean[:2]), ("goal", self.goal)):
            dist = omap.signed_distances(point)
            worst = int(np.argmin(dist))
            if dist[worst] - omap.robot_radius < 0.0:
                raise ProblemError.for_field(
                    name, point,
                    f"in collision with obstacles[{worst}] (signed distance "
                    f"{dist[worst]:.4g} m < robot_radius {omap.robot_radius:.4g} m)")

    def _check_landmark_ids(self) -> None:
        """One integer id per landmark, each in ``[0, MAX_LANDMARK_ID]``, all different."""
        ids = np.asarray(self.landmark_ids)
        L = self.landmarks.shape[0]
        integral = ids.dtype.kind in "iu" or (
            ids.dtype.kind == "f" and bool(np.all(np.isfinite(ids)))
            and bool(np.all(ids == np.round(ids)))
        )
        if ids.shape != (L,) or not integral:
            raise ProblemError.for_field("landmark_ids", ids,
                                         f"need {L} integers (one per landmark)")
        if ids.size and (ids.min() < 0 or ids.max() > MAX_LANDMARK_ID):
            raise ProblemError.for_field(
                "landmark_ids", ids,
                f"ids must be in [0, {MAX_LANDMARK_ID}] (uint32 messages, int32 marker ids)")
        if np.unique(ids).size != ids.size:
            raise ProblemError.for_field("landmark_ids", ids, "ids must be unique")

    # -- initial guess ----------------------------------------------------------
    def initial_guess(self) -> np.ndarray:
        """Return the optimizer's start.

        ``initial_controls`` if given, else :func:`straight_line_controls`.

        The ``initial_guess`` of a ``Plan`` request, when given, replaces it.
        """
        if self.initial_controls is not None:
            return np.array(self.initial_controls, dtype=float)
        return straight_line_controls(self)

    # -- (de)serialisation ------------------------------------------------------
    def to_dict(self) -> Dict[str, Any]:
        """Plain ``dict`` of lists/floats/strings (JSON- and YAML-safe).

        ``from_dict(p.to_dict())`` reproduces ``p``.
        """
        out: Dict[str, Any] = {
            "name": self.name,
            "motion_model": self.motion_model,
            "observation_model": self.observation_model,
            "horizon": int(self.horizon),
            "start_mean": self.start_mean.tolist(),
            "initial_covariance": self.initial_covariance.tolist(),
            "goal": self.goal.tolist(),
            "goal_radius": float(self.goal_radius),
            "control_bound": float(self.control_bound),
            "control_weight": self.control_weight.tolist(),
            "process_noise": self.process_noise.tolist(),
            "measurement_noise": float(self.measurement_noise),
            "landmarks": self.landmarks.tolist(),
            "landmark_ids": [int(i) for i in np.asarray(self.landmark_ids).tolist()],
            "distance_coeff": float(self.distance_coeff),
            "motion_params": dict(self.motion_params or {}),
        }
        if self.bearing_noise != 0.0:
            out["bearing_noise"] = float(self.bearing_noise)
        if self.landmark_covariances is not None:
            out["landmark_covariances"] = np.asarray(self.landmark_covariances).tolist()
        if self.initial_controls is not None:
            out["initial_controls"] = np.asarray(self.initial_controls).tolist()
        if self.obstacles:
            out["obstacles"] = [o.to_dict() for o in self.obstacles]
            out["robot_radius"] = float(self.robot_radius)
            out["collision_probability"] = float(self.collision_probability)
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "PlanningProblem":
        """Build a problem from a plain mapping (YAML/JSON).

        Besides the dataclass fields it accepts:

        * matrix fields (``initial_covariance``, ``process_noise``,
          ``control_weight``) given as a scalar ``s`` (``s I``) or a 1-D list
          (``diag``);
        * ``initial_waypoints: {waypoints: [[x, y], ...], steps_per_segment: [..]}``
          instead of ``initial_controls`` (single integrator only; see
          :func:`controls_from_path`). The old key ``initial_path`` is accepted with a
          :class:`DeprecationWarning` (until the next release): in ROS ``initial_path``
          is the planner parameter of flat controls, a different concept;
        * a ``description`` key, which is ignored.

        Raises
        ------
        ProblemError
            Not a mapping, a missing required field, or an unknown key.
        """
        if not isinstance(d, Mapping):
            raise ProblemError.for_field("problem", d, "must be a mapping of field names to values")
        d = dict(d)
        d.pop("description", None)
        path = d.pop("initial_waypoints", None)
        if "initial_path" in d:
            if path is not None:
                raise ProblemError.for_field("initial_path", d["initial_path"],
                                             "give initial_waypoints only")
            warnings.warn("problem file key 'initial_path' (waypoints) is deprecated: "
                          "use 'initial_waypoints'", DeprecationWarning, stacklevel=2)
            path = d.pop("initial_path")
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(d) - known)
        if unknown:
            raise ProblemError.for_field(unknown[0], d[unknown[0]],
                                         f"unknown field; known fields: {sorted(known)}")
        required = [
            f.name
            for f in cls.__dataclass_fields__.values()
            if f.default is MISSING and f.default_factory is MISSING
        ]
        for name in required:
            if name not in d:
                raise ProblemError(f"{name} = <missing>: required field", field=name)
        n_guess = {
            "initial_covariance": np.size(d.get("start_mean", [])),
            "process_noise": np.size(d.get("start_mean", [])),
            "control_weight": (2 if d.get("motion_model") == "unicycle"
                               else np.size(d.get("start_mean", []))),
        }
        for name in _MATRIX_FIELDS:
            val = d[name]
            arr = as_float_array(name, val)
            if arr.ndim == 0:
                d[name] = float(arr) * np.eye(int(n_guess[name]))
            elif arr.ndim == 1:
                d[name] = np.diag(arr)
        if isinstance(d.get("horizon"), float) and float(d["horizon"]).is_integer():
            d["horizon"] = int(d["horizon"])
        if path is not None:
            if d.get("initial_controls") is not None:
                raise ProblemError.for_field("initial_waypoints", path,
                                             "give initial_waypoints or initial_controls, not both")
            if d.get("motion_model") != "single_integrator":
                raise ProblemError.for_field(
                    "initial_waypoints", path,
                    "waypoint paths are supported for single_integrator only")
            if (not isinstance(path, Mapping) or "waypoints" not in path
                    or "steps_per_segment" not in path):
                raise ProblemError.for_field(
                    "initial_waypoints", path,
                    "need {waypoints: [[x, y], ...], steps_per_segment: [...]}")
            d["initial_controls"] = controls_from_path(path["waypoints"], path["steps_per_segment"])
        if d.get("name") is None:
            d["name"] = ""
        return cls(**d)

    def copy(self, **changes: Any) -> "PlanningProblem":
        """Return a deep copy with some fields replaced."""
        d = self.to_dict()
        d.update(changes)
        return PlanningProblem.from_dict(d)


def straight_line_controls(problem: PlanningProblem) -> np.ndarray:
    """Straight-line initial guess to the goal.

    Single integrator: ``K`` equal steps ``(x_g - x_0) / K``.  Unicycle: turn
    toward the goal within ``r_u``, then drive straight (see
    :meth:`~og_planner.core.models.motion_model.Unicycle.straight_line_controls`).

    Parameters
    ----------
    problem : PlanningProblem

    Returns
    -------
    ndarray, shape (K, n_u)
    """
    return problem.motion().straight_line_controls(problem.start_mean, problem.goal,
                                                   int(problem.horizon), problem.control_bound)


def controls_from_path(waypoints: Sequence[Sequence[float]],
                       steps_per_segment: Sequence[int]) -> np.ndarray:
    """Single-integrator controls following a polyline in equal steps per segment.

    Segment ``j`` from ``waypoints[j]`` to ``waypoints[j+1]`` is walked in
    ``steps_per_segment[j]`` equal steps (paper Section V initial path).

    Parameters
    ----------
    waypoints : sequence of (x, y), length S + 1
    steps_per_segment : sequence of int, length S

    Returns
    -------
    ndarray, shape (sum(steps_per_segment), 2)

    Raises
    ------
    ProblemError
        Mismatched lengths or non-positive step counts.
    """
    wp = as_float_array("initial_waypoints.waypoints", waypoints)
    steps = list(steps_per_segment)
    if wp.ndim != 2 or wp.shape[1] != 2 or wp.shape[0] != len(steps) + 1:
        raise ProblemError.for_field(
            "initial_waypoints.waypoints", waypoints,
            f"need {len(steps) + 1} points (x, y) for {len(steps)} segments"
        )
    if any((not isinstance(s, (int, np.integer))) or isinstance(s, bool) or s < 1 for s in steps):
        raise ProblemError.for_field("initial_waypoints.steps_per_segment", steps,
                                     "need positive integers")
    rows = [np.repeat(((wp[j + 1] - wp[j]) / s)[None, :], s, axis=0) for j, s in enumerate(steps)]
    return np.concatenate(rows, axis=0)

