"""The true system of the experiments, without ROS: stepping, noise and measurements.

:class:`RobotSimulator` holds the true state ``x_t`` of the robot and advances it with the
planning core's motion model, ``x_{t+1} = f(x_t, u_t, w_t)``, ``w_t ~ N(0, Sigma_w)``, and
measures every row of the core's observation model (each landmark by each of its kinds) at
the new state, ``z_{t+1} = h(x_{t+1}; l) + nu``, ``nu ~ N(0, R_s(x_{t+1}))`` with the
sensor's ``R_s,ii = sigma_kind + c r_i^2`` (the distance-dependent variance of the core). No
model math lives here: ``f``, ``h`` and ``R`` come from the motion and observation models.
The values of bearing rows are wrapped to ``[-pi, pi)``, as a bearing sensor reports them.

Uncertain beacons (``landmark_covariances``): the true beacon positions are drawn once per
run, ``l_true = l + delta``, ``delta ~ N(0, Sigma_l)`` per beacon, from a stream of their own
(:func:`beacon_offsets`: ``default_rng(SeedSequence(seed, spawn_key=(1,)))``, i.e.
``SeedSequence(seed).spawn(2)[1]``), so the run's other draws are those without beacon
covariances. The sensor measures the true beacons with its own noise ``R_s`` (without the
beacon term); the filters keep the model's folded ``R = R_s + H Sigma_l H^T`` and the mapped
beacons. Without covariances (or without noise) nothing is drawn and ``l_true = l``.

This is the one implementation of the true system: ``sim_robot_node``
(:mod:`sim_robot.sim_robot_node`) and the offline Monte Carlo
(:mod:`og_planner.core.evaluation.monte_carlo`) both step this class, so the same seed gives
the same numbers offline and through the ROS graph.

Random draws (``numpy.random.default_rng(seed)``), in this order, so that a run is
reproducible from its seed:

1. at each reset without a given state: ``x_0 ~ N(start_mean, initial_covariance)``
   (``n_x`` standard normals);
2. at each step: first ``w_t`` (``n_w`` standard normals), then ``nu`` (``n_z`` standard
   normals, one per row). ``nu`` is drawn even when the step turns out singular (the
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
from og_planner.core.models.observation_model import (
    SINGULAR_DISTANCE,
    ObservationModel,
    make_observation_model,
    wrap_angle,
)
from og_planner.core.models.problem import PlanningProblem, check_covariance

__all__ = [
    'BEACON_SPAWN_KEY',
    'Measurement',
    'RobotBatch',
    'RobotSimulator',
    'StepResult',
    'beacon_offsets',
    'sensor_model',
    'standard_normals',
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
        Observation model name (``"range"``, ``"range_squared"``, ``"bearing"`` or
        ``"range_bearing"``).
    landmark_ids : ndarray of int, shape (n_z,)
        The landmark of each value (model row order).
    values : ndarray, shape (n_z,)
        ``h(x_t; l_true) + nu``, bearings wrapped to ``[-pi, pi)``.
    variances : ndarray, shape (n_z,)
        The sensor's ``R_s,ii(x_t)`` (the model's ``R_ii`` without beacon covariances; also
        when the noise is off).
    kinds : ndarray of str, shape (n_z,), optional
        The kind of each value (``RangeMeasurement.kinds``: the model's ``row_kinds``).
    """

    step: int
    model: str
    landmark_ids: np.ndarray
    values: np.ndarray
    variances: np.ndarray
    kinds: Optional[np.ndarray] = None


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


#: Spawn key of the beacon stream (:func:`beacon_offsets`): ``SeedSequence(seed).spawn(2)[1]``.
BEACON_SPAWN_KEY = (1,)


def sensor_model(observation: ObservationModel) -> ObservationModel:
    """Return the sensor's own model: ``observation`` without its beacon covariances (``R_s``)."""
    if observation.landmark_covariances is None:
        return observation
    o = observation
    return make_observation_model(o.kind, o.landmarks, o.variance, o.landmark_ids,
                                  o.distance_coeff, o.bearing_variance, None, o.heading_index)


def beacon_offsets(observation: ObservationModel, seeds: Sequence[int]) -> Optional[np.ndarray]:
    """Return the true beacons' offsets ``delta`` from the mapped ones, shape ``(N, L, 2)``.

    Run ``seed`` draws ``delta_l = F_l z_l`` for the beacons in order, ``z ~ N(0, I)`` from
    ``default_rng(SeedSequence(seed, spawn_key=BEACON_SPAWN_KEY))`` (``F_l`` as
    ``multivariate_normal(0, Sigma_l, method='eigh')`` transforms; a zero ``Sigma_l`` gives
    0), a stream apart from the run's ``default_rng(seed)``. None without
    ``landmark_covariances``.
    """
    cov = observation.landmark_covariances
    if cov is None:
        return None
    F = np.stack([_gaussian_factor(c) for c in cov])
    z = np.stack([np.random.default_rng(np.random.SeedSequence(
        int(s), spawn_key=BEACON_SPAWN_KEY)).standard_normal(F.shape[:2]) for s in seeds])
    return np.einsum('lij,nlj->nli', F, z).reshape(len(seeds), cov.shape[0], 2)


def _measure_rows(observation: ObservationModel, sensor: ObservationModel, X: np.ndarray,
                  offsets: Optional[np.ndarray]) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``h``, the sensor's ``R_s`` and measurability of every row at ``X`` (N, n_x).

    With the beacons at ``l + offsets`` (N, L, 2): ``h(x; l + delta) = h(x - delta; l)`` (the
    rows depend on ``p - l``), evaluated per beacon on the shifted states. Without offsets:
    the model's ``linearize`` and ``measurable``.
    """
    if offsets is None:
        h, _, R, _ = observation.linearize(X)
        return h, R, observation.measurable(X)
    h = np.empty((X.shape[0], sensor.n_z))
    R = np.empty_like(h)
    measurable = np.ones(X.shape[0], dtype=bool)
    for k in range(sensor.landmarks.shape[0]):
        Xk = np.array(X, dtype=float)
        Xk[:, :2] -= offsets[:, k]
        hk, _, Rk, _ = sensor.linearize(Xk)
        r = sensor.row_landmarks == k
        h[:, r], R[:, r] = hk[:, r], Rk[:, r]
        if np.any(sensor.angular[r]):
            d = Xk[:, :2] - sensor.landmarks[k]
            measurable &= np.hypot(d[:, 0], d[:, 1]) >= SINGULAR_DISTANCE
    return h, R, measurable


def _wrap_bearings(observation: ObservationModel, values: np.ndarray) -> np.ndarray:
    """Return the values with their bearing rows wrapped to ``[-pi, pi)`` (a bearing sensor's)."""
    if not observation.angular.any():
        return values
    return np.where(observation.angular, wrap_angle(values), values)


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
        self._sensor = sensor_model(self.observation)
        self._offsets: Optional[np.ndarray] = None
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
    def true_landmarks(self) -> np.ndarray:
        """The true beacon positions of the run, ``l + delta`` (a copy), shape ``(L, 2)``."""
        lm = self.observation.landmarks
        return lm.copy() if self._offsets is None else lm + self._offsets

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
            ``>= 0`` reseeds the generator first and draws the true beacons of the run
            (:func:`beacon_offsets`; with beacon covariances and noise); ``-1`` (default)
            keeps both.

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
            offsets = (beacon_offsets(self.observation, [seed]) if self.simulate_noise
                       else None)
            self._offsets = None if offsets is None else offsets[0]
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
        obs = self.observation
        if self._offsets is None:
            obs.check_measurable(x)
            variances = np.diag(obs.R(x)).copy()  # R_ii = sigma_kind + c r_i^2 at x
            values = np.asarray(obs.h(x), dtype=float) + np.sqrt(variances) * nu_std
        else:
            h, R, ok = _measure_rows(obs, self._sensor, x[None], self._offsets[None])
            if not ok[0]:
                o = self._sensor
                make_observation_model(o.kind, self.true_landmarks, o.variance, o.landmark_ids,
                                       o.distance_coeff, o.bearing_variance, None,
                                       o.heading_index).check_measurable(x)
            variances = R[0]
            values = h[0] + np.sqrt(variances) * nu_std
        return Measurement(
            step=self._step,
            model=obs.kind,
            landmark_ids=obs.landmark_ids[obs.row_landmarks],
            values=_wrap_bearings(obs, values),
            variances=variances,
            kinds=obs.row_kinds.copy(),
        )

    def _gaussian(self, mean: np.ndarray, covariance: np.ndarray) -> np.ndarray:
        return self.rng.multivariate_normal(mean, covariance, method='eigh')


class _SeedWords(np.random.bit_generator.ISeedSequence):
    """A seed sequence whose state words are already computed (see :func:`standard_normals`)."""

    def __init__(self, words: np.ndarray) -> None:
        self.words = words

    def generate_state(self, n_words: int, dtype: type = np.uint32) -> np.ndarray:
        """Return the precomputed words (PCG64 asks for 4 uint64)."""
        return self.words


def _seed_sequence_words(seeds: np.ndarray) -> np.ndarray:
    """``SeedSequence(seed).generate_state(4, uint64)`` of many seeds ``< 2**32`` at once.

    numpy's seed-sequence hash (O'Neill's ``seed_seq`` with ``pool_size = 4``: the entropy
    mixed into the pool with ``hashmix``/``mix``, then the state generated from the pool)
    in uint32 arithmetic on arrays; a test checks it against numpy for many seeds.
    """
    u32 = np.uint32
    init_a, mult_a, init_b, mult_b = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
    mix_l, mix_r, shift = u32(0xCA01F9DD), u32(0x4973F715), u32(16)
    with np.errstate(over="ignore"):
        hc = u32(init_a)

        def hashmix(value: np.ndarray, hc: np.uint32) -> Tuple[np.ndarray, np.uint32]:
            value = value ^ hc
            hc = u32(hc * u32(mult_a))
            value = value * hc
            return value ^ (value >> shift), hc

        pool = []
        for i in range(4):
            v, hc = hashmix(seeds.astype(u32) if i == 0 else np.zeros(seeds.size, u32), hc)
            pool.append(v)
        for src in range(4):
            for dst in range(4):
                if src != dst:
                    h, hc = hashmix(pool[src], hc)
                    r = mix_l * pool[dst] - mix_r * h
                    pool[dst] = r ^ (r >> shift)
        hb = u32(init_b)
        out = []
        for i in range(8):
            d = pool[i % 4] ^ hb
            hb = u32(hb * u32(mult_b))
            d = d * hb
            out.append(d ^ (d >> shift))
    words = np.stack(out, axis=1).astype(np.uint64)
    return words[:, 0::2] | (words[:, 1::2] << np.uint64(32))


def standard_normals(seeds: Sequence[int], size: int) -> np.ndarray:
    """Return the first ``size`` draws of ``default_rng(seed).standard_normal`` per seed.

    Exactly those numbers (``default_rng(seed)`` is PCG64 seeded by ``SeedSequence(seed)``),
    computed with the seed sequences of all seeds hashed at once
    (:func:`_seed_sequence_words`): about 11 us per seed instead of 30 us.

    Parameters
    ----------
    seeds : sequence of int
        ``>= 0``.
    size : int

    Returns
    -------
    ndarray, shape (len(seeds), size)
    """
    s = np.asarray(seeds, dtype=np.int64).reshape(-1)
    out = np.empty((s.size, int(size)))
    small = (s >= 0) & (s < 2 ** 32)
    words = _seed_sequence_words(s[small].astype(np.uint64))
    k = 0
    for i in range(s.size):
        if small[i]:
            gen = np.random.Generator(np.random.PCG64(_SeedWords(words[k])))
            k += 1
        else:
            gen = np.random.default_rng(int(s[i]))
        out[i] = gen.standard_normal(int(size))
    return out


def _gaussian_factor(covariance: np.ndarray) -> np.ndarray:
    """Return ``F`` with ``x = mean + z F^T``, as ``multivariate_normal(method='eigh')``."""
    s, V = np.linalg.eigh(covariance)
    return V * np.sqrt(np.abs(s))


class RobotBatch:
    """N true robots at once, run ``i`` drawing what ``RobotSimulator.reset(seed=seeds[i])`` does.

    Run ``i`` has its own generator ``numpy.random.default_rng(seeds[i])`` and uses its
    stream in :class:`RobotSimulator`'s order (``x_0``, then per step ``w_t`` and ``nu``, as
    ``multivariate_normal(..., method='eigh')`` transforms standard normals), so its numbers
    depend on its seed only, never on ``N`` or on how runs are batched. All
    ``n_x + K (n_w + n_z)`` standard normals of a run are drawn at construction, and its true
    beacons (:func:`beacon_offsets`, with beacon covariances and noise).

    Parameters
    ----------
    problem : PlanningProblem
    seeds : sequence of int
        One per run (``>= 0``).
    horizon : int
        Steps to draw noise for.
    simulate_noise : bool, optional
        ``False``: ``x_0 = start_mean`` and no noise (nothing is drawn).

    Attributes
    ----------
    state : ndarray, shape (N, n_x)
        The true states ``x_t``.
    offsets : ndarray, shape (N, L, 2), or None
        The true beacons' offsets ``delta`` from the mapped ones (None: the mapped ones).
    step_index : int
    """

    def __init__(self, problem: PlanningProblem, seeds: Sequence[int], horizon: int,
                 simulate_noise: bool = True) -> None:
        self.motion, self.observation = validate_system(problem)
        seeds = [_as_seed(s) for s in seeds]
        if any(s < 0 for s in seeds):
            raise ProblemError.for_field('seed', min(seeds), 'must be >= 0')
        n, nw, L, K = self.motion.n_x, self.motion.n_w, self.observation.n_z, int(horizon)
        self.simulate_noise = bool(simulate_noise)
        self._shape = (n, nw, L, K)
        mean = np.array(problem.start_mean, dtype=float)
        if self.simulate_noise:
            draws = standard_normals(seeds, n + K * (nw + L))
            F0 = _gaussian_factor(np.array(problem.initial_covariance, dtype=float))
            self._Fw = _gaussian_factor(np.array(problem.process_noise, dtype=float))
            self.state = mean + draws[:, :n] @ F0.T
            self._noise = draws[:, n:].reshape(len(seeds), K, nw + L)
        else:
            self.state = np.repeat(mean[None, :], len(seeds), axis=0)
            self._noise = None
        self._sensor = sensor_model(self.observation)
        self.offsets = beacon_offsets(self.observation, seeds) if self.simulate_noise else None
        self.step_index = 0

    @property
    def runs(self) -> int:
        """``N``."""
        return int(self.state.shape[0])

    def initial_states(self) -> np.ndarray:
        """``x_0`` of every run (a copy; only before the first :meth:`step`)."""
        return self.state.copy()

    def step(self, U: np.ndarray, active: Optional[np.ndarray] = None
             ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Apply ``u_t`` to every run: ``x_{t+1} = f(x_t, u_t, w_t)``, measure at ``x_{t+1}``.

        Parameters
        ----------
        U : ndarray, shape (N, n_u)
        active : ndarray of bool, shape (N,), optional
            Runs that step (default all); the others keep their state (their noise is
            still consumed, as a stopped run's stream would be).

        Returns
        -------
        state : ndarray, shape (N, n_x)
            ``x_{t+1}`` (a copy).
        values : ndarray, shape (N, n_z)
            ``h(x_{t+1}; l_true) + sqrt(R_s,ii(x_{t+1})) nu`` (every row, model order;
            bearings wrapped to ``[-pi, pi)``).
        variances : ndarray, shape (N, n_z)
            The sensor's ``R_s,ii(x_{t+1})``.
        measured : ndarray of bool, shape (N,)
            False where there is no measurement (a bearing sensor on a landmark).
        """
        n, nw, L, K = self._shape
        t = self.step_index
        if t >= K:
            raise ProblemError.for_field('step', t, f'the noise was drawn for {K} steps')
        U = np.asarray(U, dtype=float)
        if self._noise is not None:
            w = self._noise[:, t, :nw] @ self._Fw.T
            nu = self._noise[:, t, nw:]
            x_next = np.asarray(self.motion.f(self.state, U, w), dtype=float)
        else:
            nu = np.zeros((self.runs, L))
            x_next = np.asarray(self.motion.f(self.state, U), dtype=float)
        if active is not None:
            x_next = np.where(np.asarray(active, dtype=bool)[:, None], x_next, self.state)
        self.state = x_next
        self.step_index = t + 1
        h, variances, measurable = _measure_rows(self.observation, self._sensor, x_next,
                                                 self.offsets)
        values = _wrap_bearings(self.observation, h + np.sqrt(variances) * nu)
        return x_next.copy(), values, variances, measurable
