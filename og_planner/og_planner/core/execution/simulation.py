"""The true system of the experiments, without ROS: stepping, noise and measurements.

:class:`RobotSimulator` holds the true state ``x_t`` of the robot and advances it with the
planning core's motion model, ``x_{t+1} = f(x_t, u_t, w_t)``, ``w_t ~ N(0, Sigma_w)``, and
measures every landmark with the core's observation model at the new state,
``z_{t+1} = h(x_{t+1}) + nu``, ``nu ~ N(0, R(x_{t+1}))`` with
``R_ii = sigma_nu + c r_i^2`` (the distance-dependent variance of the core). No model math
lives here: ``f``, ``h`` and ``R`` come from the motion and observation models.

This is the one implementation of the true system: ``sim_robot_node``
(:mod:`sim_robot.sim_robot_node`) and the offline Monte Carlo
(:mod:`og_planner.core.evaluation.monte_carlo`) both step this class, so the same seed gives
the same numbers offline and through the ROS graph.

Random draws (``numpy.random.default_rng(seed)``), in this order, so that a run is
reproducible from its seed:

1. at each reset without a given state: ``x_0 ~ N(start_mean, initial_covariance)``
   (``n_x`` standard normals);
2. at each step: first ``w_t`` (``n_w`` standard normals), then ``nu`` (``L`` standard
   normals, one per landmark). ``nu`` is drawn even when the step turns out singular (the
   state on a landmark), so the stream does not depend on where the robot went.

Gaussian vectors are drawn with ``Generator.multivariate_normal(..., method='eigh')``, which
accepts singular (PSD) covariances and always consumes ``dim`` standard normals. With
``simulate_noise=False`` nothing is drawn: ``x_0 = start_mean``, ``w = 0``, ``nu = 0``; the
reported variances are still the model's ``R_ii``.

The sensor measures wherever its measurement is defined; whether the measurement can be
used (the estimator's Jacobian ``H`` is undefined on a range landmark) is the estimator's
decision (:meth:`~og_planner.core.estimation.ekf.BeliefEKF.update` then does a predict-only step
with the reason). So on a landmark (``r < 1e-9``): range and range-squared are measured (``h``
is 0 there, ``R`` is defined); the bearing of the landmark one sits on is undefined
(:meth:`~og_planner.core.models.observation_model.ObservationModel.check_measurable`), and that
step yields no measurement (:attr:`StepResult.measurement` is ``None``, the
:class:`~og_planner.core.models.errors.ObservationSingularityError` is reported, never raised).

No rclpy import here (numpy only).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from og_planner.core.models.checks import finite_array, finite_vector
from og_planner.core.models.errors import ObservationSingularityError, ProblemError
from og_planner.core.models.motion_model import MotionModel
from og_planner.core.models.observation_model import ObservationModel
from og_planner.core.models.problem import PlanningProblem, check_covariance

__all__ = [
    'Measurement',
    'RobotSimulator',
    'StepResult',
    'validate_system',
]


@dataclass(frozen=True)
class Measurement:
    """The landmark measurements of one step.

    Attributes
    ----------
    step : int
        Step ``t`` at whose true state ``x_t`` they were taken.
    model : str
        Observation model name (``"range"``, ``"range_squared"`` or ``"bearing"``).
    landmark_ids : ndarray of int, shape (L,)
    values : ndarray, shape (L,)
        ``h(x_t) + nu``.
    variances : ndarray, shape (L,)
        ``R_ii(x_t)``, the model's variances (also when the noise is off).
    """

    step: int
    model: str
    landmark_ids: np.ndarray
    values: np.ndarray
    variances: np.ndarray


@dataclass(frozen=True)
class StepResult:
    """Outcome of :meth:`RobotSimulator.step`.

    Attributes
    ----------
    step : int
        The new step ``t + 1``.
    state : ndarray, shape (n_x,)
        The new true state ``x_{t+1}`` (a copy).
    measurement : Measurement or None
        The measurement of step ``t + 1``; ``None`` when it is undefined (a bearing sensor
        on a landmark).
    singularity : ObservationSingularityError or None
        Why there is no measurement.
    """

    step: int
    state: np.ndarray
    measurement: Optional[Measurement]
    singularity: Optional[ObservationSingularityError] = None


def validate_system(problem: PlanningProblem) -> Tuple[MotionModel, ObservationModel]:
    """Check the parts of a problem that define the true system and build its models.

    Only what the robot simulates is checked (the goal, horizon and control bound belong to
    the planner): the motion model and ``start_mean`` (shape ``(n_x,)``, finite), the
    covariances ``initial_covariance`` (``n_x x n_x``) and ``process_noise``
    (``n_w x n_w``) — finite, symmetric, PSD within the core's tolerances — and the
    observation model (kind, landmarks, ids, variance, distance coefficient).

    Parameters
    ----------
    problem : PlanningProblem

    Returns
    -------
    motion : MotionModel
    observation : ObservationModel

    Raises
    ------
    ProblemError
        Naming the first offending field.
    """
    motion = problem.motion()
    finite_array('start_mean', problem.start_mean, (motion.n_x,), f'for {motion.name}')
    check_covariance('initial_covariance', np.asarray(problem.initial_covariance, dtype=float),
                     motion.n_x)
    check_covariance('process_noise', np.asarray(problem.process_noise, dtype=float), motion.n_w)
    observation = problem.observation()
    return motion, observation


def _as_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ProblemError.for_field('seed', seed, 'must be an integer (>= 0 reseeds, -1 keeps)')
    if seed < -1:
        raise ProblemError.for_field('seed', seed,
                                     'must be >= 0 (reseed) or -1 (keep the generator)')
    return int(seed)


class RobotSimulator:
    """The true robot: state, seeded noise, measurements of every landmark.

    Parameters
    ----------
    problem : PlanningProblem
        The true system: motion and observation models, ``start_mean``,
        ``initial_covariance``, ``process_noise``, ``measurement_noise``,
        ``distance_coeff``, landmarks (checked by :func:`validate_system`).
    seed : int, optional
        Seed of the generator (``>= 0``); the simulator starts reset with it (default 0).
    simulate_noise : bool, optional
        ``False``: ``x_0 = start_mean``, ``w = 0``, ``nu = 0`` (default ``True``).

    Raises
    ------
    ProblemError
        Invalid problem or seed.

    Examples
    --------
    >>> sim = RobotSimulator(problem, seed=1)          # doctest: +SKIP
    >>> result = sim.step([0.5, 0.0])                    # doctest: +SKIP
    >>> result.step, result.measurement.values          # doctest: +SKIP
    """

    def __init__(self, problem: PlanningProblem, seed: int = 0,
                 simulate_noise: bool = True) -> None:
        self.motion, self.observation = validate_system(problem)
        self.problem = problem
        self.simulate_noise = bool(simulate_noise)
        self._start_mean = np.array(problem.start_mean, dtype=float)
        self._initial_covariance = np.array(problem.initial_covariance, dtype=float)
        self._process_noise = np.array(problem.process_noise, dtype=float)
        seed = _as_seed(seed)
        if seed < 0:
            raise ProblemError.for_field('seed', seed, 'the initial seed must be >= 0')
        self.rng: np.random.Generator = np.random.default_rng(seed)
        self._state = self._start_mean.copy()
        self._step = 0
        self._last_measurement: Optional[Measurement] = None
        self.reset(seed=seed)

    # -- read-only views ---------------------------------------------------------------
    @property
    def n_x(self) -> int:
        """State dimension."""
        return int(self.motion.n_x)

    @property
    def n_u(self) -> int:
        """Control dimension."""
        return int(self.motion.n_u)

    @property
    def step_index(self) -> int:
        """Current step ``t`` (0 after a reset)."""
        return self._step

    @property
    def state(self) -> np.ndarray:
        """The true state ``x_t`` (a copy)."""
        return self._state.copy()

    @property
    def last_measurement(self) -> Optional[Measurement]:
        """Measurement of the current step (``None`` at step 0 or after a singular step)."""
        return self._last_measurement

    # -- validation --------------------------------------------------------------------
    def check_state(self, state: Sequence[float]) -> np.ndarray:
        """Return ``state`` checked: finite, length ``n_x``; else ``ProblemError`` naming it."""
        return finite_vector('state', state, self.n_x, f'for {self.motion.name}')

    def check_control(self, values: Sequence[float]) -> np.ndarray:
        """Return ``values`` checked: finite, length ``n_u``; else ``ProblemError`` naming it."""
        return finite_vector('values', values, self.n_u, f'(the control) for {self.motion.name}')

    # -- simulation --------------------------------------------------------------------
    def reset(self, state: Optional[Sequence[float]] = None, seed: int = -1) -> np.ndarray:
        """Put the robot back to step 0.

        Parameters
        ----------
        state : sequence of float, optional
            The true state ``x_0``; ``None`` or empty: drawn from
            ``N(start_mean, initial_covariance)`` (``start_mean`` without noise).
        seed : int, optional
            ``>= 0`` reseeds the generator first; ``-1`` (default) keeps it.

        Returns
        -------
        ndarray, shape (n_x,)
            The new true state.

        Raises
        ------
        ProblemError
            ``state`` of the wrong length or not finite, ``seed < -1``; nothing changes then.
        """
        seed = _as_seed(seed)
        given = None
        if state is not None and len(state) > 0:
            given = self.check_state(state)
        if seed >= 0:
            self.rng = np.random.default_rng(seed)
        if given is not None:
            x0 = given
        elif self.simulate_noise:
            x0 = self._gaussian(self._start_mean, self._initial_covariance)
        else:
            x0 = self._start_mean.copy()
        self._state = x0
        self._step = 0
        self._last_measurement = None
        return self._state.copy()

    def step(self, control: Sequence[float]) -> StepResult:
        """Apply ``u_t``: ``x_{t+1} = f(x_t, u_t, w_t)``, then measure at ``x_{t+1}``.

        Parameters
        ----------
        control : sequence of float, length n_u

        Returns
        -------
        StepResult

        Raises
        ------
        ProblemError
            Malformed control (see :meth:`check_control`); the state does not change.
        """
        u = self.check_control(control)
        if self.simulate_noise:
            w = self._gaussian(np.zeros(self._process_noise.shape[0]), self._process_noise)
            nu_std = self.rng.standard_normal(self.observation.n_z)
        else:
            w = np.zeros(self._process_noise.shape[0])
            nu_std = np.zeros(self.observation.n_z)
        x_next = np.asarray(self.motion.f(self._state, u, w), dtype=float).reshape(-1)
        self._state = x_next
        self._step += 1
        try:
            measurement = self._measure(x_next, nu_std)
        except ObservationSingularityError as err:
            self._last_measurement = None
            return StepResult(self._step, x_next.copy(), None, err)
        self._last_measurement = measurement
        return StepResult(self._step, x_next.copy(), measurement, None)

    def _measure(self, x: np.ndarray, nu_std: np.ndarray) -> Measurement:
        # The sensor's own domain (bearing on a landmark), not the estimator's Jacobian.
        self.observation.check_measurable(x)
        variances = np.diag(self.observation.R(x)).copy()  # R_ii = sigma_nu + c r_i^2 at x
        values = np.asarray(self.observation.h(x), dtype=float) + np.sqrt(variances) * nu_std
        return Measurement(
            step=self._step,
            model=self.observation.kind,
            landmark_ids=self.observation.landmark_ids.copy(),
            values=values,
            variances=variances,
        )

    def _gaussian(self, mean: np.ndarray, covariance: np.ndarray) -> np.ndarray:
        return self.rng.multivariate_normal(mean, covariance, method='eigh')
