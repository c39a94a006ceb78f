"""ROS 2 node ``sim_robot``: the simulated true system of og_planner's experiments.

A thin adapter around the core's true systems (no model math here): in ``mode: lockstep``
:class:`~og_planner.core.execution.simulation.RobotSimulator` (one plan step per command,
the offline Monte Carlo's), in ``mode: timed`` a base driver,
:class:`~og_planner.core.execution.base_driver.BaseDriver`.

Graph (all names relative but ``/tf``, ``/clock`` and ``/diagnostics``;
``docs/ARCHITECTURE.md``). Every frame id below has ``frame_prefix`` (default "")
prepended: ``frame_id`` (``map``), ``odom_frame_id`` (``odom``), ``sensor_frame_id``
(``base_link``).

* subscribes ``cmd`` (og_interfaces_msgs/ControlCommand; reliable, volatile, depth 10) —
  lockstep commands (ignored and counted in timed mode);
* subscribes ``cmd_vel`` (geometry_msgs/TwistStamped, or Twist with ``cmd_vel_stamped:
  false``; reliable, depth 10) — timed mode: the held velocity command (unicycle
  ``v = linear.x``, ``omega = angular.z``; single integrator ``u = (linear.x, linear.y)
  step_duration``, ``step_duration = 1 / control_rate``), zeroed after ``cmd_timeout`` s
  without a valid one (ignored and counted in lockstep mode);
* publishes ``range`` (og_interfaces_msgs/RangeMeasurement; sensor-data QoS) — noisy
  measurements of every landmark, header frame ``base_link``. Lockstep: one message per
  step (``step`` = t + 1), stamped with the ground truth of the step. Timed: the range /
  range_squared rows at ``range_rate`` and the bearing rows at ``bearing_rate`` in separate
  messages with ``kinds`` filled, ``header.stamp`` the sample time, ``step`` the integration
  step count since the reset;
* publishes ``odom`` (nav_msgs/Odometry, frame ``odom``, child ``base_link``; reliable,
  depth 10) — wheel odometry: the twist measured (timed: commanded + ``odom_twist_noise``;
  lockstep: the command itself, noise-free, so that lockstep stays deterministic), the pose
  its dead-reckoned integral from the identity at each reset, covariances filled
  (:mod:`sim_robot.base_messages`). Timed: at ``odom_rate`` (also while idle); lockstep: at
  each reset and step;
* publishes ``/tf`` (tf2_msgs/TFMessage, reliable, depth 100) — ``odom -> base_link``, the
  odometry's pose with its stamp (never the ground truth); without tf2_msgs installed it
  says so once and publishes no TF;
* publishes ``ground_truth`` (geometry_msgs/PoseStamped in ``map``; reliable, depth 10) and
  ``ground_truth_state`` (og_interfaces_msgs/BeliefState, the full true state, zero
  covariance, ``step``) — for evaluation only; lockstep: at each reset and step, with the
  stamp of the step's measurement; timed: at each integration step where odometry or a
  measurement is published, with the same stamp;
* publishes ``/clock`` (rosgraph_msgs/Clock; reliable, depth 1) with ``publish_clock``: the
  simulated time at ``clock_rate``, advancing ``real_time_factor`` simulated seconds per
  wall-clock second from 0 at start-up; everything the node publishes is then stamped with
  it (and ``cmd_timeout`` runs on it). Without it the node's clock stamps (the system
  time, or ``/clock`` of another source with ``use_sim_time: true``); the node's timers
  run on the steady clock either way, so they never wait for its own ``/clock``;
* publishes ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) at 1 Hz and after each reset,
  singular step or new collision; with obstacles (the obstacle parameters, the planner's
  names) also ``in_collision``, ``clearance`` [m], ``collision_steps`` (published true
  states in collision) and ``collisions`` (entries into collision), level WARN while in
  collision. The robot is not stopped by an obstacle (no contact is modelled: as in the
  Monte Carlo, a collision is counted, not prevented); a change of the obstacle
  parameters does not reset it;
* serves ``reset_robot`` (og_interfaces_msgs/ResetRobot);
* publishes ``robot_info`` (og_interfaces_msgs/RobotInfo; reliable, transient local, depth
  1: latched) — the ready signal, published once the node serves ``reset_robot`` and steps
  on ``cmd`` and again after every reconfiguration (``revision`` + 1): ready flag, mode,
  motion and observation model, state and control dimensions, landmarks, workspace bound,
  the noises and the prior of the true system and its control bound, the timed mode's
  rates and the published frames.
  Clients (the tracker, og-demo) wait for it instead of guessing start-up times.

Stepping: ``mode: lockstep`` (default) — a command for the current step ``t`` is applied and
the robot publishes ``ground_truth`` and ``RangeMeasurement(step=t+1)``; a command for
``t - 1`` (a retransmission) re-publishes the last ground truth and measurement; any other
step is ignored (warning, counted). ``mode: timed`` — the base driver integrates the true
system on a fixed grid of ``1 / rate_hz`` s of the node's time (a steady timer at
``rate_hz`` catches up every whole step due; a clock jump backwards or of more than
``MAX_CATCH_UP`` s re-anchors the grid, counted as ``clock_jumps``), each step the fraction
``(1 / rate_hz) / step_duration`` of a plan step with process noise ``fraction Sigma_w``
(:mod:`og_planner.core.execution.base_driver`). Malformed commands (wrong length,
non-finite values) and commands above the actuator limit (``||u||_2 > control_bound``,
relative tolerance 1e-6; for ``cmd_vel`` ``u`` is the control above) are refused with a
warning, counted and recorded in ``/diagnostics`` (``refused commands``, ``last
refusal``), never applied (timed: the held command stays, its timeout is not renewed); so
is a step that would take the state beyond ``|x|, |y| <= workspace_bound`` (or to a
non-finite value): the robot stays where it is, its generator unchanged in lockstep (a
lockstep client gets no measurement for it; a timed robot also drops its held command).
A bearing sensor exactly on one of its landmarks (the bearing is undefined there; range
and range-squared are defined, 0) publishes no bearing measurement for that step (ground
truth still), logs a throttled warning and is counted. ``reset_robot`` refuses a state that
is not finite or whose position lies outside ``|x|, |y| <= workspace_bound`` (success
false, the message names ``state``; the robot is unchanged). A switch of ``mode`` starts a
new episode (step 0) at the current true state.

Shutdown: SIGINT/SIGTERM at any moment end the spin after the callback in progress (a
reset or a step completes and is published whole), then the node is destroyed; exit code 0.

Parameters: see :func:`sim_robot.settings.parameter_specs` and ``config/sim_robot.yaml``;
``scenario`` (read-only) gives the defaults of the problem parameters, which have the
planner's names and meaning. Bad values are refused through the ``on_set_parameters``
callback with a reason (an integer for a double is accepted and converted); changing a
problem parameter or ``seed`` rebuilds the true system and resets the robot. Invalid
start-up parameters end the process with exit code 1 and a message naming the parameter.

Run: ``sim_robot_node --ros-args --params-file <file>``.
"""
from __future__ import annotations

import copy
import sys
from typing import Any, Dict, List, Optional

import numpy as np

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy,
                       qos_profile_sensor_data)
from rclpy.time import Time as RclpyTime
from rclpy.timer import Timer

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock as ClockMsg

from og_interfaces_msgs.msg import (BeliefState, ControlCommand, RangeMeasurement,
                                    RobotInfo)
try:  # a ROS install has tf2_msgs; scripts/setup.sh builds a minimal one where it lacks
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - depends on the install
    TFMessage = None
from og_interfaces_msgs.srv import ResetRobot

from og_planner.ros import conversions
from og_planner.core.execution.base_driver import (BaseDriver, OdometrySample, SensorSample,
                                                   Tick, WheelOdometry, control_to_twist,
                                                   twist_to_control)
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.scenarios import load_scenario
from og_planner.ros.field_values import flat, time_step_of
from og_planner.ros.node_runner import run_node
from og_planner.ros.parameters import ParameterError, declare, declare_parameters
from og_planner.ros.problem_parameters import OBSTACLE_PARAMETERS
from og_planner.ros.refusals import RefusalLog

from .base_messages import odometry_msg, odometry_transform, twist_values
from .settings import (RESET_PARAMETERS, SCENARIO_PARAMETER, TIMING_PARAMETERS,
                       SimRobotSettings, describe_problem, parameter_specs,
                       settings_from_parameters)
from og_planner.core.execution.simulation import Measurement, RobotSimulator, StepResult
from og_planner.core.models.geometry import yaw_to_quaternion

from .stepping import (CollisionMonitor, CommandAction, check_command_bound, check_workspace,
                       classify_command, planar_pose)

NODE_NAME = 'sim_robot'

#: QoS of ``cmd`` and ``cmd_vel``: reliable, volatile, depth 10.
CMD_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=10,
                     reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.VOLATILE)
#: QoS of ``ground_truth``, ``ground_truth_state`` and ``odom``: reliable, depth 10.
GROUND_TRUTH_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=10,
                              reliability=QoSReliabilityPolicy.RELIABLE)
#: QoS of ``robot_info``: latched (reliable, transient local, depth 1).
ROBOT_INFO_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1,
                            reliability=QoSReliabilityPolicy.RELIABLE,
                            durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
#: QoS of ``/clock``: reliable, depth 1 (matches rclpy's best-effort clock subscription).
CLOCK_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1,
                       reliability=QoSReliabilityPolicy.RELIABLE)
#: Seconds between two identical warnings of a kind.
WARN_THROTTLE_S = 1.0
#: Largest lag the timed mode integrates after [s]; beyond it the grid is re-anchored.
MAX_CATCH_UP = 2.0


class SimRobotConfigError(ParameterError):
    """The start-up parameters do not describe a valid true system."""


class SimRobotNode(Node):
    """The simulated robot (see the module docstring).

    Parameters
    ----------
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``context``, ``parameter_overrides``,
        ``namespace``).

    Raises
    ------
    SimRobotConfigError
        The start-up parameters are invalid (the message names the parameter).

    Attributes
    ----------
    simulator : RobotSimulator
        The lockstep true system.
    driver : BaseDriver
        The timed true system.
    counters : dict of str to int
        ``commands_received`` (``cmd`` and ``cmd_vel``), ``commands_applied`` (timed mode:
        taken as the held command), ``commands_retransmitted``, ``commands_ignored`` (wrong
        step, or the other mode's topic), ``commands_rejected`` (every refused command:
        malformed, above ``control_bound``, or leaving the workspace),
        ``commands_over_bound`` and ``steps_outside_workspace`` (those two kinds of it),
        ``command_timeouts`` (held commands zeroed by ``cmd_timeout``), ``singular_steps``
        (no measurement: a bearing on a landmark), ``clock_jumps`` (timed grid re-anchored),
        ``resets`` (service calls, problem-parameter and mode changes).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._scenario = self._load_scenario()
        #: Refused parameter changes, resets and commands, for /diagnostics.
        self.refusals = RefusalLog(('parameters', 'resets', 'commands'))
        try:
            self._params = declare_parameters(
                self, parameter_specs(self._scenario),
                check=lambda values: settings_from_parameters(values, self._scenario),
                refusals=self.refusals)
            settings = settings_from_parameters(self._params.values(), self._scenario)
            self.settings: SimRobotSettings = settings
            self._build_systems()
            #: Is the true robot in collision (obstacle parameters; /diagnostics).
            self.collisions = CollisionMonitor(settings.problem.obstacle_map())
        except ProblemError as err:
            raise SimRobotConfigError(f'invalid parameter: {err}') from None
        self._specs = self._params.specs
        self.counters: Dict[str, int] = dict.fromkeys(
            ('commands_received', 'commands_applied', 'commands_retransmitted',
             'commands_ignored', 'commands_rejected', 'commands_over_bound',
             'steps_outside_workspace', 'command_timeouts', 'singular_steps', 'clock_jumps',
             'resets'), 0)
        self._last_range: Optional[RangeMeasurement] = None
        self._last_pose: Optional[PoseStamped] = None
        self._last_singular = ''
        # Time: the steady clock runs the timers; the simulated clock (publish_clock) or the
        # node's clock stamps. The timed grid's time 0 is _epoch_ns (None: not yet valid).
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Simulated time (publish_clock) = base + real_time_factor * (steady - anchor).
        self._sim_base_ns, self._sim_anchor_ns = 0, self._steady.now().nanoseconds
        self._epoch_ns: Optional[int] = None

        self._range_pub = self.create_publisher(RangeMeasurement, 'range', qos_profile_sensor_data)
        self._pose_pub = self.create_publisher(PoseStamped, 'ground_truth', GROUND_TRUTH_QOS)
        # The full true state with its step (evaluation only: NEES, bags); zero covariance.
        self._state_pub = self.create_publisher(BeliefState, 'ground_truth_state',
                                                GROUND_TRUTH_QOS)
        self._odom_pub = self.create_publisher(Odometry, 'odom', GROUND_TRUTH_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # odom -> base_link (tf2's broadcaster QoS: depth 100).
        self._tf_pub = (self.create_publisher(TFMessage, '/tf', 100)
                        if TFMessage is not None else None)
        if self._tf_pub is None:
            self.get_logger().warning('tf2_msgs is not installed: odom -> base_link is not '
                                      'published on /tf (odom has it)')
        self._clock_pub = (self.create_publisher(ClockMsg, '/clock', CLOCK_QOS)
                           if settings.publish_clock else None)
        self._cmd_sub = self.create_subscription(ControlCommand, 'cmd', self._on_command, CMD_QOS)
        self._cmd_vel_sub = self.create_subscription(
            TwistStamped if settings.cmd_vel_stamped else Twist, 'cmd_vel', self._on_cmd_vel,
            CMD_QOS)
        self._reset_srv = self.create_service(ResetRobot, 'reset_robot', self._on_reset)
        self._info_pub = self.create_publisher(RobotInfo, 'robot_info', ROBOT_INFO_QOS)
        self._info_revision = -1
        self._diag_timer = self.create_timer(1.0, self.publish_diagnostics, clock=self._steady)
        self._clock_timer = (self.create_timer(1.0 / settings.clock_rate, self._on_clock_timer,
                                               clock=self._steady)
                             if settings.publish_clock else None)
        self._step_timer: Optional[Timer] = None
        self._configure_step_timer()

        self.add_post_set_parameters_callback(self._after_set_parameters)

        self._start_episode(self.true_state)
        # Serving reset_robot and stepping on cmd from here on: the ready signal.
        self.publish_robot_info()
        timing = settings.timing
        self.get_logger().info(
            f'true system ({self.get_parameter("scenario").value}): '
            f'{describe_problem(settings.problem)}; mode {settings.mode}'
            + (f' at {timing.rate_hz:g} Hz (odom {timing.odom_rate:g} Hz, range '
               f'{timing.range_rate:g} Hz, bearing {timing.bearing_rate:g} Hz)'
               if settings.mode == 'timed' else '')
            + f', seed {settings.seed}, noise {"on" if settings.simulate_noise else "off"}; '
            f'x_0 = {self.true_state.tolist()}')

    # -- parameters ----------------------------------------------------------------------
    def _load_scenario(self) -> PlanningProblem:
        try:
            declare(self, SCENARIO_PARAMETER)
            return load_scenario(self.get_parameter(SCENARIO_PARAMETER.name).value)
        except ProblemError as err:
            raise SimRobotConfigError(f'invalid parameter: {err}') from None

    def _build_systems(self) -> None:
        """Build both true systems (and the lockstep odometry) from :attr:`settings`."""
        settings = self.settings
        self.simulator: RobotSimulator = RobotSimulator(
            settings.problem, seed=settings.seed, simulate_noise=settings.simulate_noise)
        self.driver: BaseDriver = BaseDriver(
            settings.problem, settings.timing, seed=settings.seed,
            simulate_noise=settings.simulate_noise,
            time=getattr(getattr(self, 'driver', None), 'time', 0.0),
            state_check=self._check_workspace)
        self._lockstep_odometry = WheelOdometry(self.simulator.motion)

    def _check_workspace(self, state: np.ndarray) -> None:
        check_workspace(state, self.settings.workspace_bound, field='state')

    @property
    def timed(self) -> bool:
        """Whether the robot runs in ``mode: timed``."""
        return self.settings.mode == 'timed'

    @property
    def true_state(self) -> np.ndarray:
        """The true state of the active mode's system (a copy)."""
        return self.driver.state if self.timed else self.simulator.state

    def _after_set_parameters(self, parameters: List[Parameter]) -> None:
        """Apply the (validated) parameters: rebuild and reset, re-time, or switch the mode."""
        names = {p.name for p in parameters} & set(self._specs)
        if not names:
            return
        try:
            settings = settings_from_parameters(self._params.values(), self._scenario)
        except ProblemError as err:  # pragma: no cover - validated by the layer
            self.get_logger().error(f'parameters set but invalid: {err}')
            return
        old = self.settings
        if old.publish_clock and settings.real_time_factor != old.real_time_factor:
            # The simulated time goes on from now at the new factor (no jump).
            self._sim_base_ns = self.now_ns()
            self._sim_anchor_ns = self._steady.now().nanoseconds
        self.settings = settings
        if names & set(OBSTACLE_PARAMETERS):
            # The obstacles do not touch the dynamics: the robot is not reset.
            self.collisions.obstacles = settings.problem.obstacle_map()
            self.collisions.update(self.true_state)
        if settings.mode != old.mode:
            self._epoch_ns = None  # the timed grid restarts at its first step timer
        if old.publish_clock and settings.clock_rate != old.clock_rate:
            self.destroy_timer(self._clock_timer)
            self._clock_timer = self.create_timer(1.0 / settings.clock_rate,
                                                  self._on_clock_timer, clock=self._steady)
        if names & set(RESET_PARAMETERS):
            self._build_systems()
            self.counters['resets'] += 1
            self._start_episode(self.true_state)
            self.get_logger().warning(
                f'parameters {sorted(names & set(RESET_PARAMETERS))} changed: true system '
                f'rebuilt ({describe_problem(settings.problem)}) and reset with seed '
                f'{settings.seed}; x_0 = {self.true_state.tolist()}')
        else:
            if 'simulate_noise' in names:
                self.simulator.simulate_noise = settings.simulate_noise
                self.driver.simulate_noise = settings.simulate_noise
            if names & set(TIMING_PARAMETERS):
                self.driver.retime(settings.timing)
            if settings.mode != old.mode:
                # A new episode at the current true state of the old mode's system.
                state = self.driver.state if old.mode == 'timed' else self.simulator.state
                if settings.mode == 'timed':
                    self.driver.reset(state)
                else:
                    self.simulator.reset(state)
                self.counters['resets'] += 1
                self._start_episode(state)
        if (settings.mode, settings.rate_hz) != (old.mode, old.rate_hz):
            self._configure_step_timer()
            self.get_logger().info(
                f'mode {settings.mode}'
                + (f' at {settings.rate_hz:g} Hz' if settings.mode == 'timed' else ''))
        self.publish_robot_info()

    def _configure_step_timer(self) -> None:
        if self._step_timer is not None:
            self.destroy_timer(self._step_timer)
            self._step_timer = None
        if self.timed:
            self._step_timer = self.create_timer(1.0 / self.settings.rate_hz,
                                                 self._on_step_timer, clock=self._steady)

    # -- time ----------------------------------------------------------------------------
    def now_ns(self) -> int:
        """Return the node's time [ns]: simulated (``publish_clock``) or its ROS clock's."""
        if self.settings.publish_clock:
            elapsed = self._steady.now().nanoseconds - self._sim_anchor_ns
            return self._sim_base_ns + int(round(elapsed * self.settings.real_time_factor))
        return self.get_clock().now().nanoseconds

    def _stamp(self, ns: Optional[int] = None) -> Time:
        return RclpyTime(nanoseconds=self.now_ns() if ns is None else ns).to_msg()

    def _driver_stamp(self, time: float) -> Time:
        return self._stamp(int(self._epoch_ns or 0) + int(round(time * 1e9)))

    def _driver_now(self) -> Optional[float]:
        """Return the time on the driver's grid [s] (anchored first); None before a clock."""
        now = self.now_ns()
        if now <= 0 and not self.settings.publish_clock:
            return None  # use_sim_time and no /clock yet
        if self._epoch_ns is None:
            self._epoch_ns = now
            self.driver.rebase(0.0)
        return (now - self._epoch_ns) * 1e-9

    def _advance(self) -> Optional[float]:
        """Integrate the timed robot up to now and publish what is due; return the time."""
        t = self._driver_now()
        if t is None:
            return None
        lag = t - self.driver.time
        if lag < -self.driver.period or lag > MAX_CATCH_UP:
            self.counters['clock_jumps'] += 1
            self.get_logger().warning(
                f'the clock jumped by {lag:+.3f} s against the timed robot\'s '
                f'{self.driver.time:.3f} s: the integration grid restarts at the new time '
                '(the state kept)', throttle_duration_sec=WARN_THROTTLE_S)
            self.driver.rebase(t)
            return t
        for tick in self.driver.advance_to(t):
            self._publish_tick(tick)
        return t

    def _on_step_timer(self) -> None:
        self._advance()

    def _on_clock_timer(self) -> None:
        if self._clock_pub is not None:
            self._clock_pub.publish(ClockMsg(clock=self._stamp()))
        if self.timed:
            self._advance()

    # -- commands and stepping -----------------------------------------------------------
    def _on_cmd_vel(self, msg: Any) -> None:
        self.counters['commands_received'] += 1
        if not self.timed:
            self._ignore('ignored cmd_vel: the robot is in lockstep mode (commands on cmd)')
            return
        values = twist_values(msg)
        if not all(np.isfinite(values)):
            self._refuse_command(f'rejected malformed cmd_vel: values must be finite, got '
                                 f'linear {values[:3]}, angular {values[3:]}')
            return
        u = twist_to_control(self.driver.motion, values[0], values[1], values[5],
                             self.driver.step_duration)
        try:
            u = check_command_bound(u, self.settings.problem.control_bound)
        except ProblemError as err:
            self.counters['commands_over_bound'] += 1
            self._refuse_command(f'refused cmd_vel (not applied, the held command stays): '
                                 f'u = {u.tolist()} from the twist: {err}')
            return
        t = self._advance()  # integrate up to now with the old command first
        if t is None:
            t = self.driver.time
        self.driver.command(u, t)
        self.counters['commands_applied'] += 1

    def _ignore(self, message: str) -> None:
        self.counters['commands_ignored'] += 1
        self.get_logger().warning(message, throttle_duration_sec=WARN_THROTTLE_S)

    def _on_command(self, msg: ControlCommand) -> None:
        self.counters['commands_received'] += 1
        if self.timed:
            self._ignore(f'ignored command for step {msg.step}: the robot is in timed mode '
                         '(velocity commands on cmd_vel)')
            return
        try:
            control = self.simulator.check_control(msg.values)
        except ProblemError as err:
            self._refuse_command(f'rejected malformed command for step {msg.step}: {err}')
            return
        try:
            control = check_command_bound(control, self.settings.problem.control_bound)
        except ProblemError as err:
            self.counters['commands_over_bound'] += 1
            self._refuse_command(f'refused command for step {msg.step} (not '
                                 f'applied, the robot stays at step '
                                 f'{self.simulator.step_index}): {err}')
            return
        current = self.simulator.step_index
        action = classify_command(current, int(msg.step))
        if action is CommandAction.APPLY:
            result = self._step_within_workspace(control, int(msg.step))
            if result is not None:
                self.counters['commands_applied'] += 1
                self._dead_reckon(control)
                self._publish_step(result)
        elif action is CommandAction.RETRANSMISSION:
            self.counters['commands_retransmitted'] += 1
            self._republish()
        else:
            self._ignore(
                f'ignored command for step {msg.step}: the robot is at step {current} '
                f'(accepts step {current}, or {current - 1} as a retransmission)'
                if current >= 1 else
                f'ignored command for step {msg.step}: the robot is at step 0 (accepts step 0)')

    def _refuse_command(self, message: str) -> None:
        """Count, record (``/diagnostics``) and log a refused command; nothing is applied."""
        self.counters['commands_rejected'] += 1
        self.refusals.record('commands', message)
        self.get_logger().warning(message, throttle_duration_sec=WARN_THROTTLE_S)

    def _step_within_workspace(self, control: np.ndarray, step: int) -> Optional[StepResult]:
        """Step a copy of the simulator; keep it only if the new state is in the workspace.

        A state beyond ``|x|, |y| <= workspace_bound`` (or not finite) is refused: the
        simulator, its generator included, stays as it was (``None`` is returned, the
        refusal counted as ``steps_outside_workspace``).
        """
        trial = copy.deepcopy(self.simulator)
        result = trial.step(control)
        try:
            check_workspace(result.state, self.settings.workspace_bound, field='state')
        except ProblemError as err:
            self.counters['steps_outside_workspace'] += 1
            self._refuse_command(f'refused command for step {step}: the step would '
                                 f'leave the workspace (not applied, the robot stays at step '
                                 f'{self.simulator.step_index}): {err}')
            return None
        self.simulator = trial
        return result

    def _dead_reckon(self, control: np.ndarray) -> None:
        """Lockstep odometry: integrate an applied command, noise-free (deterministic)."""
        odometry = self._lockstep_odometry
        motion = self.simulator.motion
        odometry.integrate(motion, control, np.zeros((motion.n_u, motion.n_u)))
        odometry.twist = control_to_twist(motion, control, self.driver.step_duration)

    def _publish_step(self, result: StepResult) -> None:
        """Publish a lockstep step: ground truth, odometry and TF, the measurement."""
        stamp = self._stamp()
        self._last_pose = self._pose_msg(result.state, stamp)
        self._pose_pub.publish(self._last_pose)
        self._publish_true_state(result.state, result.step, stamp)
        self._publish_odometry(self._lockstep_odometry.sample(), stamp)
        self._check_collision(result.state, result.step)
        if result.measurement is None:
            self._last_range = None
            self._singular(result.step, str(result.singularity))
            return
        self._last_range = self._range_msg(result.measurement, stamp)
        self._range_pub.publish(self._last_range)

    def _singular(self, step: int, reason: str) -> None:
        self.counters['singular_steps'] += 1
        self._last_singular = reason
        self.get_logger().warning(f'step {step}: no measurement published: {reason}',
                                  throttle_duration_sec=WARN_THROTTLE_S)
        self.publish_diagnostics()

    def _publish_tick(self, tick: Tick) -> None:
        """Publish what a timed integration step has due (truth, odometry + TF, samples)."""
        if tick.timed_out:
            self.counters['command_timeouts'] += 1
        if tick.refused is not None:
            self.counters['steps_outside_workspace'] += 1
            self._refuse_command(f'refused step {tick.step}: it would leave the workspace '
                                 f'(the robot stays, its command is zeroed): {tick.refused}')
        if not tick.due:
            return
        stamp = self._driver_stamp(tick.time)
        self._last_pose = self._pose_msg(tick.state, stamp)
        self._pose_pub.publish(self._last_pose)
        self._publish_true_state(tick.state, tick.step, stamp)
        self._check_collision(tick.state, tick.step)
        if tick.odometry is not None:
            self._publish_odometry(tick.odometry, stamp)
        for sample in tick.samples:
            self._range_pub.publish(self._sample_msg(sample, tick.step, stamp))
        for err in tick.singular:
            self._singular(tick.step, str(err))

    def _republish(self) -> None:
        if self._last_pose is not None:
            self._pose_pub.publish(self._last_pose)
        if self._last_range is not None:
            self._range_pub.publish(self._last_range)
        else:
            self.get_logger().warning(
                f'retransmitted command: step {self.simulator.step_index} has no measurement '
                f'to re-publish ({self._last_singular or "none taken"})',
                throttle_duration_sec=WARN_THROTTLE_S)

    # -- reset ---------------------------------------------------------------------------
    def _on_reset(self, request: ResetRobot.Request,
                  response: ResetRobot.Response) -> ResetRobot.Response:
        system = self.driver if self.timed else self.simulator
        try:
            given = list(request.state)
            if given:
                self.simulator.check_state(given)  # the length and finiteness first
                check_workspace(given, self.settings.workspace_bound)
            if self.timed:
                self._advance()  # the time up to now belongs to the old episode
            state = system.reset(given or None, seed=int(request.seed))
        except ProblemError as err:
            response.success = False
            response.message = f'reset refused: {err}'
            self.get_logger().warning(response.message)
            self.refusals.record('resets', response.message)
            self.publish_diagnostics()
            return response
        self.counters['resets'] += 1
        self._start_episode(state)
        response.success = True
        response.state = [float(v) for v in state]
        how = 'given' if len(request.state) else (
            'drawn from N(start_mean, initial_covariance)' if system.simulate_noise
            else 'start_mean (noise off)')
        seed = f'reseeded with {request.seed}' if request.seed >= 0 else 'generator kept'
        response.message = f'reset to step 0, state {how}, {seed}'
        self.get_logger().info(f'{response.message}: x_0 = {response.state}')
        return response

    def _start_episode(self, state: np.ndarray) -> None:
        """Step 0: forget the last outputs; publish the ground truth of x_0, odometry at 0."""
        self._last_range = None
        self._last_singular = ''
        self._lockstep_odometry.reset()
        if self.timed and self._epoch_ns is not None:
            stamp = self._driver_stamp(self.driver.time)  # the grid time of the reset
        # (else the first step's timer anchors the grid: not while the node starts up)
        else:
            stamp = self._stamp()
        self._last_pose = self._pose_msg(state, stamp)
        self._pose_pub.publish(self._last_pose)
        self._publish_true_state(state, 0, stamp)
        odometry = self.driver.odometry if self.timed else self._lockstep_odometry
        self._publish_odometry(odometry.sample(), stamp)
        self._check_collision(state, 0)
        self.publish_diagnostics()

    def _check_collision(self, state: np.ndarray, step: int) -> None:
        """Note whether the published true state is in collision (warn on each new one).

        The robot is not stopped (the simulation does not model contact): the collision is
        reported in ``/diagnostics`` (``in_collision``, ``clearance``, ``collision_steps``,
        ``collisions``; level WARN while in collision) and logged.
        """
        if self.collisions.update(state):
            self.get_logger().warning(
                f'step {step}: the robot is in collision with an obstacle (clearance '
                f'{self.collisions.clearance:.4g} m; robot_radius '
                f'{self.settings.problem.robot_radius:g} m); it is not stopped',
                throttle_duration_sec=WARN_THROTTLE_S)
            self.publish_diagnostics()

    def _publish_true_state(self, state: np.ndarray, step: int, stamp: Time) -> None:
        n = len(state)
        self._state_pub.publish(conversions.belief_to_msg(
            np.asarray(state, dtype=float), np.zeros((n, n)), step, stamp=stamp,
            frame_id=self.settings.frame_id))

    def _publish_odometry(self, sample: OdometrySample, stamp: Time) -> None:
        """Publish ``odom`` and the transform ``odom -> base_link`` of the same stamp."""
        msg = odometry_msg(sample, self.settings.problem.motion_model, stamp,
                           self.settings.odom_frame_id, self.settings.sensor_frame_id)
        self._odom_pub.publish(msg)
        if self._tf_pub is not None:
            self._tf_pub.publish(TFMessage(transforms=[odometry_transform(msg)]))

    # -- messages ------------------------------------------------------------------------
    def _pose_msg(self, state: np.ndarray, stamp: Time) -> PoseStamped:
        msg = PoseStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = self.settings.frame_id
        x, y, yaw = planar_pose(state, self.settings.problem.motion_model)
        msg.pose.position.x, msg.pose.position.y = x, y
        q = yaw_to_quaternion(yaw)
        (msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z,
         msg.pose.orientation.w) = q
        return msg

    def _range_msg(self, measurement: Measurement, stamp: Time) -> RangeMeasurement:
        msg = conversions.measurement_to_msg(
            measurement.step, measurement.model, measurement.landmark_ids, measurement.values,
            measurement.variances, stamp=stamp, frame_id=self.settings.sensor_frame_id)
        kinds = [str(k) for k in self.simulator.observation.row_kinds]
        if len(set(kinds)) > 1:  # a mixed model names the kind of every value
            msg.kinds = kinds
        return msg

    def _sample_msg(self, sample: SensorSample, step: int, stamp: Time) -> RangeMeasurement:
        msg = conversions.measurement_to_msg(
            step, self.settings.problem.observation_model, sample.landmark_ids, sample.values,
            sample.variances, stamp=stamp, frame_id=self.settings.sensor_frame_id)
        msg.kinds = list(sample.kinds)
        return msg

    def diagnostic_status(self) -> DiagnosticStatus:
        """Build the node's :class:`DiagnosticStatus` (level WARN after singular steps)."""
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: simulation'
        status.hardware_id = self.get_fully_qualified_name()
        warn = self.counters['singular_steps'] > 0
        status.level = DiagnosticStatus.WARN if warn else DiagnosticStatus.OK
        status.message = (f'{self.counters["singular_steps"]} step(s) on a landmark without a '
                          'measurement' if warn else 'ok')
        if self.collisions.in_collision:
            status.level = DiagnosticStatus.WARN
            status.message = (f'in collision (clearance {self.collisions.clearance:.4g} m)'
                              + ('' if not warn else f'; {status.message}'))
        timing = self.settings.timing
        entries = {
            'step': self.driver.step_index if self.timed else self.simulator.step_index,
            'mode': self.settings.mode,
            'rate_hz': self.settings.rate_hz,
            'simulate_noise': self.simulator.simulate_noise,
            'seed': self.settings.seed,
            'motion_model': self.settings.problem.motion_model,
            'observation_model': self.settings.problem.observation_model,
            **self.counters,
            'last_singularity': self._last_singular,
            **self.refusals.values(),
            **self.collisions.values(),
        }
        if self.timed:
            entries.update(time=f'{self.driver.time:.6f}', odom_rate=timing.odom_rate,
                           range_rate=timing.range_rate, bearing_rate=timing.bearing_rate,
                           cmd_timeout=timing.cmd_timeout,
                           held_command=self.driver.held_control.tolist())
        status.values = [KeyValue(key=k, value=str(v)) for k, v in entries.items()]
        return status

    def robot_info(self) -> RobotInfo:
        """Build the node's current :class:`RobotInfo` (``ready`` true, the current revision)."""
        problem = self.settings.problem
        msg = RobotInfo()
        msg.header.stamp = self._stamp()
        msg.header.frame_id = self.settings.frame_id
        msg.ready = True
        msg.revision = max(0, self._info_revision)
        msg.mode = self.settings.mode
        msg.motion_model = problem.motion_model
        msg.state_dim = int(self.simulator.n_x)
        msg.control_dim = int(self.simulator.n_u)
        msg.observation_model = problem.observation_model
        msg.time_step = time_step_of(problem)
        msg.landmarks = conversions.landmarks_to_msg(problem)
        msg.workspace_bound = float(self.settings.workspace_bound)
        msg.measurement_noise = float(problem.measurement_noise)
        msg.distance_noise_coeff = float(problem.distance_coeff)
        msg.bearing_noise = float(problem.bearing_noise)
        msg.process_noise = flat(problem.process_noise)
        msg.start_mean = flat(problem.start_mean)
        msg.initial_covariance = flat(problem.initial_covariance)
        msg.control_bound = float(problem.control_bound)
        timing = self.settings.timing
        msg.rate_hz, msg.control_rate = timing.rate_hz, timing.control_rate
        msg.cmd_timeout, msg.odom_rate = timing.cmd_timeout, timing.odom_rate
        msg.range_rate, msg.bearing_rate = timing.range_rate, timing.bearing_rate
        msg.odom_twist_noise = (list(timing.odom_twist_noise) if self.settings.simulate_noise
                                else [])
        msg.odom_frame_id = self.settings.odom_frame_id
        msg.base_frame_id = self.settings.sensor_frame_id
        msg.publish_clock = self.settings.publish_clock
        return msg

    def publish_robot_info(self) -> None:
        """Publish ``robot_info`` (latched) with the next revision."""
        self._info_revision += 1
        self._info_pub.publish(self.robot_info())

    def publish_diagnostics(self) -> None:
        """Publish the diagnostics now (also done at 1 Hz, after resets and singular steps)."""
        msg = DiagnosticArray()
        msg.header.stamp = self._stamp()
        msg.status = [self.diagnostic_status()]
        self._diag_pub.publish(msg)


def main(args: Optional[List[str]] = None) -> int:
    """Run the node until SIGINT/SIGTERM (exit code 0; 1 for invalid parameters).

    :func:`og_planner.ros.node_runner.run_node`: a signal sets a flag, the callback in progress
    finishes, then the spin loop ends and the node is destroyed.
    """
    return run_node(SimRobotNode, NODE_NAME, args=args, refusal='', unique_name=True)


if __name__ == '__main__':
    sys.exit(main())
