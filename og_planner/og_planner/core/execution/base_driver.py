"""The timed true system as a base driver runs it (held twists, odometry, sensor streams).

Held velocity commands, integration at a fixed rate, wheel odometry and sensors sampled at
their own rates; no ROS.

``sim_robot_node`` in ``mode: timed`` (:mod:`sim_robot.sim_robot_node`) is a thin adapter
around :class:`BaseDriver`; the lockstep mode keeps the core's
:class:`~og_planner.core.execution.simulation.RobotSimulator` (one plan step per command)
and dead-reckons its odometry with :class:`WheelOdometry`.

Time. The driver integrates on a fixed grid ``t_k = t_a + k h``, ``h = 1 / rate_hz``
(``t_a`` the anchor: the start, or the last :meth:`BaseDriver.rebase`); a caller advances it
to a clock time with :meth:`BaseDriver.advance_to`, which integrates every whole step up to
it. A step of length ``h`` is the fraction ``h / step_duration`` of a plan step
(:meth:`~og_planner.core.models.motion_model.MotionModel.step_duration` at ``control_rate``:
the unicycle's ``dt``, ``1 / control_rate`` for the single integrator): the motion model's
:meth:`~og_planner.core.models.motion_model.MotionModel.partial` of that fraction with the
held control, and process noise ``w ~ N(0, fraction Sigma_w)`` (a Wiener process, the
contract of issue 17; fractions above 1 are split into equal sub-steps). So over one plan
step's duration the noise variance adds up to ``Sigma_w``, as in the lockstep model, and with
the noise off the pose after ``n`` steps is the partial model applied ``n`` times.

Commands are velocities (a twist, :func:`twist_to_control`): the unicycle's
``u = (v, omega)`` per second; the single integrator's displacement per plan step
``u = (v_x, v_y) step_duration``. The driver holds the last command (:meth:`BaseDriver.command`)
for ``cmd_timeout`` s of its time; a step starting later than that uses ``u = 0`` (the base
driver's safety stop; counted once per held command).

Wheel odometry (:class:`WheelOdometry`): the measured twist is the commanded one plus
``N(0, diag(odom_twist_noise)^2)`` (the standard deviations of ``v`` and ``omega``, or of
``v_x`` and ``v_y``), drawn once per integration step; the odometry pose is the dead-reckoned
integral of the measured twist (the same partial model), from the identity (the zero state) at
each reset, with its covariance propagated as ``P <- A P A^T + B S Q S^T B^T`` (``A``, ``B``
the partial model's Jacobians, ``S = du/dtwist``, ``Q`` the twist noise): the covariance of
the integrated noise, growing with the distance driven and the time.

Sensors: rows of the observation model are grouped into streams by their kind, ``range``
(``range`` and ``range_squared`` rows) at ``range_rate`` and ``bearing`` at ``bearing_rate``
(:data:`STREAM_KINDS`; a model's ``row_kinds`` when it has them, else its ``kind`` for every
row). A stream, and the odometry at ``odom_rate``, is due at the first grid time in each of
its periods (``floor(t r)`` increases; so at most once per integration step) and is sampled
at that step's true state: ``z = h(x) + sqrt(R_ii(x)) nu`` on the stream's rows. A bearing
sample on a landmark (undefined) is skipped and reported.

Random streams, per reset seed ``s``: ``x_0`` and the process noise from
``numpy.random.default_rng(s)`` in :class:`RobotSimulator`'s order (``x_0`` first, then
``w`` per step; the same ``x_0`` for the same seed); the measurement noise and the odometry
noise from their own generators ``default_rng(SeedSequence(s, spawn_key=(1,)))`` and
``(2,)``, so that sampling rates do not change the true path. With ``simulate_noise`` false
nothing is drawn.

No rclpy import here (numpy only).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.models.checks import finite_vector
from og_planner.core.models.errors import ObservationSingularityError, ProblemError
from og_planner.core.models.motion_model import MotionModel
from og_planner.core.models.observation_model import ObservationModel
from og_planner.core.models.problem import PlanningProblem

from og_planner.core.execution.simulation import validate_system

__all__ = [
    'BaseDriver',
    'DriverTiming',
    'OdometrySample',
    'SensorSample',
    'STREAM_KINDS',
    'Tick',
    'WheelOdometry',
    'control_to_twist',
    'row_kinds',
    'row_landmark_ids',
    'stream_rows',
    'twist_jacobian',
    'twist_to_control',
]

#: Sensor streams and the row kinds each carries.
STREAM_KINDS: Dict[str, Tuple[str, ...]] = {
    'range': ('range', 'range_squared'),
    'bearing': ('bearing',),
}
#: Slack of the schedule's ``floor(t r)`` against round-off of ``t = t_a + k h`` [periods].
_SCHEDULE_EPS = 1e-6


# -- twists and controls -------------------------------------------------------------------

def twist_to_control(motion: MotionModel, linear_x: float, linear_y: float, angular_z: float,
                     step_duration: float) -> np.ndarray:
    """Return the control ``u`` of a planar twist (``cmd_vel``; issue 17's contract).

    Parameters
    ----------
    motion : MotionModel
    linear_x, linear_y, angular_z : float
        The twist's ``linear.x`` [m/s], ``linear.y`` [m/s], ``angular.z`` [rad/s].
    step_duration : float
        Duration of one plan step [s] (``motion.step_duration(control_rate)``).

    Returns
    -------
    ndarray, shape (n_u,)
        Unicycle: ``(v, omega) = (linear.x, angular.z)`` (``linear.y`` is ignored: a
        differential drive cannot move sideways). Single integrator: the displacement per
        step ``(linear.x, linear.y) step_duration`` (further components 0; ``angular.z`` is
        ignored).
    """
    u = np.zeros(motion.n_u)
    if motion.name == 'unicycle':
        u[0], u[1] = linear_x, angular_z
    else:
        u[0], u[1] = linear_x * step_duration, linear_y * step_duration
    return u


def control_to_twist(motion: MotionModel, control: Sequence[float], step_duration: float
                     ) -> Tuple[float, float, float]:
    """Return ``(linear.x, linear.y, angular.z)`` of a control (the inverse map)."""
    u = np.asarray(control, dtype=float).reshape(-1)
    if motion.name == 'unicycle':
        return float(u[0]), 0.0, float(u[1])
    return float(u[0] / step_duration), float(u[1] / step_duration), 0.0


def twist_jacobian(motion: MotionModel, step_duration: float) -> np.ndarray:
    """Return ``S = du / d(a, b)``, shape ``(n_u, 2)``, of the two modelled twist components.

    ``(a, b) = (v, omega)`` for the unicycle (``S = I``), ``(v_x, v_y)`` for the single
    integrator (``S = step_duration [e_0, e_1]``).
    """
    S = np.zeros((motion.n_u, 2))
    scale = 1.0 if motion.name == 'unicycle' else float(step_duration)
    S[0, 0] = S[1, 1] = scale
    return S


# -- observation rows ------------------------------------------------------------------------

def row_kinds(observation: ObservationModel) -> np.ndarray:
    """Return the kind of each row: the model's ``row_kinds``, else its ``kind`` for all."""
    kinds = getattr(observation, 'row_kinds', None)
    if kinds is None:
        kinds = [observation.kind] * observation.n_z
    return np.asarray(kinds, dtype=str).reshape(-1)


def row_landmark_ids(observation: ObservationModel) -> np.ndarray:
    """Return the landmark id of each row (``landmark_ids[row_landmarks]`` for a mixed model)."""
    ids = np.asarray(observation.landmark_ids).reshape(-1)
    rows = getattr(observation, 'row_landmarks', None)
    return ids if rows is None else ids[np.asarray(rows, dtype=int)]


def stream_rows(observation: ObservationModel) -> Dict[str, np.ndarray]:
    """Row indices of each sensor stream of :data:`STREAM_KINDS` that has rows."""
    kinds = row_kinds(observation)
    out = {}
    for stream, members in STREAM_KINDS.items():
        rows = np.flatnonzero(np.isin(kinds, members))
        if rows.size:
            out[stream] = rows
    return out


# -- odometry ----------------------------------------------------------------------------------

class WheelOdometry:
    """Dead reckoning of a base: pose and covariance from measured twists.

    Parameters
    ----------
    motion : MotionModel
        The robot's model (the odometry pose is a state of it, ``x, y[, theta]``).

    Attributes
    ----------
    pose : ndarray, shape (n_x,)
        The dead-reckoned state in the ``odom`` frame (zero = the identity at the reset).
    covariance : ndarray, shape (n_x, n_x)
        Its covariance from the integrated twist noise.
    twist : tuple of float
        The last measured ``(linear.x, linear.y, angular.z)``.
    twist_variance : ndarray, shape (2,)
        Variances of the two modelled twist components of :attr:`twist`.
    """

    def __init__(self, motion: MotionModel) -> None:
        self.motion = motion
        self.reset()

    def reset(self) -> None:
        """Back to the identity pose, zero covariance and twist."""
        n = self.motion.n_x
        self.pose = np.zeros(n)
        self.covariance = np.zeros((n, n))
        self.twist: Tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.twist_variance = np.zeros(2)

    def integrate(self, model: MotionModel, control: np.ndarray,
                  control_covariance: np.ndarray) -> None:
        """Dead-reckon one (partial) step: ``pose <- f(pose, u)``, ``P <- A P A^T + B Q_u B^T``.

        Parameters
        ----------
        model : MotionModel
            The (partial) model of the step.
        control : ndarray, shape (n_u,)
            The measured control.
        control_covariance : ndarray, shape (n_u, n_u)
            Its noise covariance ``S Q S^T``.
        """
        A = model.A(self.pose, control)
        B = model.B(self.pose, control)
        self.pose = np.asarray(model.f(self.pose, control), dtype=float).reshape(-1)
        P = A @ self.covariance @ A.T + B @ control_covariance @ B.T
        self.covariance = 0.5 * (P + P.T)

    def sample(self) -> 'OdometrySample':
        """Return the odometry now (copies)."""
        return OdometrySample(self.pose.copy(), self.covariance.copy(), self.twist,
                              self.twist_variance.copy())


# -- the timed driver ------------------------------------------------------------------------

@dataclass(frozen=True)
class DriverTiming:
    """Rates and the timeout of :class:`BaseDriver` (all finite and > 0; noise >= 0).

    Attributes
    ----------
    rate_hz : float
        Integration rate [Hz] (``h = 1 / rate_hz``).
    control_rate : float
        The plan's step rate [Hz]: the single integrator's step duration ``1 / control_rate``.
    cmd_timeout : float
        A held command older than this [s] is replaced by zero.
    odom_rate, range_rate, bearing_rate : float
        Sampling rates [Hz] (at most once per integration step).
    odom_twist_noise : tuple of float
        Standard deviations of the two modelled twist components (``v``, ``omega`` or
        ``v_x``, ``v_y``) [m/s, rad/s].
    """

    rate_hz: float = 50.0
    control_rate: float = 20.0
    cmd_timeout: float = 0.5
    odom_rate: float = 50.0
    range_rate: float = 10.0
    bearing_rate: float = 5.0
    odom_twist_noise: Tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        """Check the values (a :class:`ProblemError` names the field)."""
        for name in ('rate_hz', 'control_rate', 'cmd_timeout', 'odom_rate', 'range_rate',
                     'bearing_rate'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0:
                raise ProblemError.for_field(name, value, 'must be finite and > 0')
        noise = finite_vector('odom_twist_noise', self.odom_twist_noise, 2)
        if np.any(noise < 0):
            raise ProblemError.for_field('odom_twist_noise', noise, 'must be >= 0 (std devs)')
        object.__setattr__(self, 'odom_twist_noise', (float(noise[0]), float(noise[1])))

    def stream_rate(self, stream: str) -> float:
        """Rate [Hz] of a stream: ``odom``, ``range`` or ``bearing``."""
        return {'odom': self.odom_rate, 'range': self.range_rate,
                'bearing': self.bearing_rate}[stream]


@dataclass(frozen=True)
class OdometrySample:
    """The wheel odometry at a grid time (:class:`WheelOdometry`'s values, copies)."""

    pose: np.ndarray
    covariance: np.ndarray
    twist: Tuple[float, float, float]
    twist_variance: np.ndarray


@dataclass(frozen=True)
class SensorSample:
    """One stream's measurement at a grid time.

    Attributes
    ----------
    stream : str
        ``range`` or ``bearing``.
    kinds : tuple of str
        The kind of each value.
    landmark_ids : ndarray of int
    values, variances : ndarray
        ``h(x) + sqrt(R_ii) nu`` and ``R_ii(x)`` on the stream's rows.
    """

    stream: str
    kinds: Tuple[str, ...]
    landmark_ids: np.ndarray
    values: np.ndarray
    variances: np.ndarray


@dataclass(frozen=True)
class Tick:
    """Outcome of one integration step of :class:`BaseDriver`.

    Attributes
    ----------
    step : int
        Integration steps since the reset (this one included).
    time : float
        The grid time at the end of the step [s, driver time].
    state : ndarray
        The true state then (a copy).
    control : ndarray
        The control applied over the step.
    odometry : OdometrySample or None
        When the odometry is due.
    samples : tuple of SensorSample
        The streams due (sampled at ``state``).
    singular : tuple of ObservationSingularityError
        Streams due but undefined there (a bearing on a landmark).
    refused : ProblemError or None
        The state check refused the step's state: the state stayed, the command was zeroed.
    timed_out : bool
        The held command expired at this step (zero from here on).
    """

    step: int
    time: float
    state: np.ndarray
    control: np.ndarray
    odometry: Optional[OdometrySample] = None
    samples: Tuple[SensorSample, ...] = ()
    singular: Tuple[ObservationSingularityError, ...] = ()
    refused: Optional[ProblemError] = None
    timed_out: bool = False

    @property
    def due(self) -> bool:
        """Whether anything is published at this step (odometry or a stream)."""
        return self.odometry is not None or bool(self.samples) or bool(self.singular)


@dataclass
class _Held:
    control: np.ndarray
    since: Optional[float] = None  # None: nothing held (zero)


class BaseDriver:
    """The timed true robot: integration on a fixed grid, odometry and sensor streams.

    See the module docstring for the model, the schedule and the random streams.

    Parameters
    ----------
    problem : PlanningProblem
        The true system (checked by
        :func:`~og_planner.core.execution.simulation.validate_system`).
    timing : DriverTiming
    seed : int, optional
        Seed of the first reset (``>= 0``).
    simulate_noise : bool, optional
        ``False``: ``x_0 = start_mean``, no process, sensor or odometry noise.
    time : float, optional
        Driver time of the start (the grid's anchor) [s].
    state_check : callable, optional
        Called with every new true state; a :class:`ProblemError` it raises refuses the step
        (the workspace bound of the node).

    Examples
    --------
    >>> driver = BaseDriver(problem, DriverTiming(rate_hz=50.0))   # doctest: +SKIP
    >>> driver.command([0.2, 0.1], time=0.0)                       # doctest: +SKIP
    >>> ticks = driver.advance_to(1.0)                              # 50 steps   # doctest: +SKIP
    """

    def __init__(self, problem: PlanningProblem, timing: DriverTiming, seed: int = 0,
                 simulate_noise: bool = True, time: float = 0.0,
                 state_check: Optional[Callable[[np.ndarray], object]] = None) -> None:
        self.motion, self.observation = validate_system(problem)
        self.problem = problem
        self.simulate_noise = bool(simulate_noise)
        self._start_mean = np.array(problem.start_mean, dtype=float)
        self._initial_covariance = np.array(problem.initial_covariance, dtype=float)
        self._process_noise = np.array(problem.process_noise, dtype=float)
        self._state_check = state_check
        self._streams = stream_rows(self.observation)
        self._kinds = row_kinds(self.observation)
        self._row_ids = row_landmark_ids(self.observation)
        self.odometry = WheelOdometry(self.motion)
        self._anchor = float(time)
        self._ticks = 0
        self._h: Optional[float] = None
        self.step_index = 0
        self._held = _Held(np.zeros(self.motion.n_u))
        self.retime(timing)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ProblemError.for_field('seed', seed, 'the initial seed must be an integer >= 0')
        self.reset(seed=int(seed))

    # -- configuration -----------------------------------------------------------------
    def retime(self, timing: DriverTiming) -> None:
        """Use new rates from the current time on (the grid is re-anchored there)."""
        step_duration = self.motion.step_duration(timing.control_rate)
        h = 1.0 / timing.rate_hz
        fraction = h / step_duration
        n_sub = max(1, int(math.ceil(fraction - 1e-12)))
        if self._h is not None:
            self._anchor, self._ticks = self.time, 0
        self.timing = timing
        self.step_duration = step_duration
        self._h = h
        self._fraction = fraction / n_sub
        self._n_sub = n_sub
        self._partial = self.motion.partial(self._fraction)
        self._S = twist_jacobian(self.motion, step_duration)

    def rebase(self, time: float) -> None:
        """Move the grid to ``time`` without integrating (a clock jump; state kept)."""
        self._anchor, self._ticks = float(time), 0

    @property
    def time(self) -> float:
        """The driver's time [s]: the last grid time integrated."""
        return self._anchor + self._ticks * self._h

    @property
    def period(self) -> float:
        """The integration step ``h = 1 / rate_hz`` [s]."""
        return self._h

    @property
    def fraction(self) -> float:
        """Fraction of a plan step of one (sub-)step of the integration."""
        return self._fraction

    @property
    def streams(self) -> Tuple[str, ...]:
        """The sensor streams this observation model has (``range`` and/or ``bearing``)."""
        return tuple(self._streams)

    @property
    def state(self) -> np.ndarray:
        """The true state (a copy)."""
        return self._state.copy()

    @property
    def held_control(self) -> np.ndarray:
        """The control a step starting now would apply (zero when none or expired)."""
        return self._held.control.copy()

    @property
    def n_x(self) -> int:
        """State dimension."""
        return int(self.motion.n_x)

    @property
    def n_u(self) -> int:
        """Control dimension."""
        return int(self.motion.n_u)

    # -- episode -----------------------------------------------------------------------
    def reset(self, state: Optional[Sequence[float]] = None, seed: int = -1) -> np.ndarray:
        """Put the robot back to step 0 (the time goes on; the held command is cleared).

        Parameters
        ----------
        state : sequence of float, optional
            ``x_0``; ``None`` or empty: drawn from ``N(start_mean, initial_covariance)``
            (``start_mean`` without noise).
        seed : int, optional
            ``>= 0`` reseeds the three generators first; ``-1`` keeps them.

        Returns
        -------
        ndarray
            The new true state.

        Raises
        ------
        ProblemError
            A malformed state or seed; nothing changes then.
        """
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < -1:
            raise ProblemError.for_field('seed', seed,
                                         'must be >= 0 (reseed) or -1 (keep the generator)')
        given = None
        if state is not None and len(state) > 0:
            given = finite_vector('state', state, self.n_x, f'for {self.motion.name}')
        if seed >= 0:
            self.rng = np.random.default_rng(int(seed))
            self.sensor_rng = np.random.default_rng(np.random.SeedSequence(int(seed),
                                                                           spawn_key=(1,)))
            self.odometry_rng = np.random.default_rng(np.random.SeedSequence(int(seed),
                                                                             spawn_key=(2,)))
        if given is not None:
            x0 = given
        elif self.simulate_noise:
            x0 = self.rng.multivariate_normal(self._start_mean, self._initial_covariance,
                                              method='eigh')
        else:
            x0 = self._start_mean.copy()
        self._state = np.asarray(x0, dtype=float).copy()
        self.step_index = 0
        self.odometry.reset()
        self._held = _Held(np.zeros(self.n_u))
        return self._state.copy()

    def command(self, control: Sequence[float], time: float) -> None:
        """Hold ``control`` (already checked) from driver time ``time`` for ``cmd_timeout`` s."""
        self._held = _Held(np.asarray(control, dtype=float).reshape(-1).copy(), float(time))

    # -- integration -------------------------------------------------------------------
    def advance_to(self, time: float, max_steps: int = 1 << 30) -> List[Tick]:
        """Integrate every whole grid step ending at or before ``time`` (at most ``max_steps``).

        Returns
        -------
        list of Tick
            One per step, in order (empty when ``time`` is before the next grid time).
        """
        ticks: List[Tick] = []
        limit = float(time) + 1e-9 * self._h
        while len(ticks) < max_steps and self._anchor + (self._ticks + 1) * self._h <= limit:
            ticks.append(self._step())
        return ticks

    def _due(self, stream: str, t0: float, t1: float) -> bool:
        r = self.timing.stream_rate(stream)
        return math.floor(t1 * r + _SCHEDULE_EPS) > math.floor(t0 * r + _SCHEDULE_EPS)

    def _step(self) -> Tick:
        t0 = self.time
        held = self._held
        timed_out = False
        if held.since is not None and t0 - held.since >= self.timing.cmd_timeout - 1e-12:
            self._held = held = _Held(np.zeros(self.n_u))
            timed_out = True
        u = held.control
        model, cov_w = self._partial, self._fraction * self._process_noise
        sigma = np.asarray(self.timing.odom_twist_noise)
        noisy = self.simulate_noise
        x = self._state
        for _ in range(self._n_sub):
            w = (self.rng.multivariate_normal(np.zeros(cov_w.shape[0]), cov_w, method='eigh')
                 if noisy else None)
            x = np.asarray(model.f(x, u, w), dtype=float).reshape(-1)
        refused = None
        try:
            if not np.all(np.isfinite(x)):
                raise ProblemError.for_field('state', x, 'values must be finite')
            if self._state_check is not None:
                self._state_check(x)
        except ProblemError as err:
            refused = err
            self._held = _Held(np.zeros(self.n_u))
            u = np.zeros(self.n_u)  # the robot did not move: neither did its wheels
        else:
            self._state = x
        # Wheel odometry: the commanded twist plus its noise, dead-reckoned.
        var = sigma ** 2 if noisy else np.zeros(2)
        Q_u = self._S @ np.diag(var) @ self._S.T
        for _ in range(self._n_sub):
            noise = (sigma * self.odometry_rng.standard_normal(2)
                     if noisy and np.any(sigma > 0) else np.zeros(2))
            u_meas = u + self._S @ noise
            self.odometry.integrate(model, u_meas, Q_u)
            self.odometry.twist = control_to_twist(self.motion, u_meas, self.step_duration)
        self.odometry.twist_variance = var
        self._ticks += 1
        self.step_index += 1
        t1 = self.time
        odometry = self.odometry.sample() if self._due('odom', t0, t1) else None
        samples, singular = [], []
        for stream, rows in self._streams.items():
            if not self._due(stream, t0, t1):
                continue
            try:
                samples.append(self._sample(stream, rows))
            except ObservationSingularityError as err:
                singular.append(err)
        return Tick(self.step_index, t1, self._state.copy(), u.copy(), odometry,
                    tuple(samples), tuple(singular), refused, timed_out)

    def _sample(self, stream: str, rows: np.ndarray) -> SensorSample:
        x = self._state
        if stream == 'bearing':
            self.observation.check_measurable(x)
        variances = np.diag(self.observation.R(x))[rows].copy()
        values = np.asarray(self.observation.h(x), dtype=float)[rows]
        if self.simulate_noise:
            values = values + np.sqrt(variances) * self.sensor_rng.standard_normal(rows.size)
        return SensorSample(stream, tuple(str(k) for k in self._kinds[rows]),
                            self._row_ids[rows].astype(int), values, variances)
