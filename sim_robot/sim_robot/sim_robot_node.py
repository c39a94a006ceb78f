"""ROS 2 node ``sim_robot``: the simulated true system of og_planner's experiments.

A thin adapter around the core's
:class:`~og_planner.core.execution.simulation.RobotSimulator` (no model math here).

Graph (all names relative; ``docs/ARCHITECTURE.md``):

* subscribes ``cmd`` (og_interfaces_msgs/ControlCommand; reliable, volatile, depth 10);
* publishes ``range`` (og_interfaces_msgs/RangeMeasurement; sensor-data QoS) — noisy
  range / range-squared / bearing measurements of every landmark, header frame
  ``sensor_frame_id``;
* publishes ``ground_truth`` (geometry_msgs/PoseStamped in ``frame_id``; reliable, depth
  10) — the true pose, for evaluation only; it has the same stamp as the measurement of the
  same step;
* publishes ``/tf`` (tf2_msgs/TFMessage, reliable, depth 100) — the same true pose as the
  transform ``frame_id`` -> ``sensor_frame_id`` (``map`` -> ``base_link``) at each reset and
  step; without tf2_msgs installed it says so once and publishes no TF;
* publishes ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) at 1 Hz and after each reset
  or singular step;
* serves ``reset_robot`` (og_interfaces_msgs/ResetRobot);
* publishes ``robot_info`` (og_interfaces_msgs/RobotInfo; reliable, transient local, depth
  1: latched) — the ready signal, published once the node serves ``reset_robot`` and steps
  on ``cmd`` and again after every reconfiguration (``revision`` + 1): ready flag, mode,
  motion and observation model, state and control dimensions, landmarks, workspace bound,
  the noises and the prior of the true system and its control bound.
  Clients (the tracker, og-demo) wait for it instead of guessing start-up times.

Stepping: ``mode: lockstep`` (default) — a command for the current step ``t`` is applied and
the robot publishes ``ground_truth`` and ``RangeMeasurement(step=t+1)``; a command for
``t - 1`` (a retransmission) re-publishes the last ground truth and measurement; any other
step is ignored (warning, counted). ``mode: timed`` — a timer at ``rate_hz`` steps with the
last valid command (zero before any). Malformed commands (wrong length, non-finite values)
and commands above the actuator limit (``||u||_2 > control_bound``, relative tolerance
1e-6) are refused with a warning, counted and recorded in ``/diagnostics`` (``refused
commands``, ``last refusal``), never applied; so is a command whose step would take the
state beyond ``|x|, |y| <= workspace_bound`` (or to a non-finite value): the robot stays
at its step, its generator unchanged, and a lockstep client gets no measurement for it.
A bearing sensor exactly on one of its landmarks (the bearing is undefined there; range
and range-squared are defined, 0) publishes no measurement for that step (ground truth
still), logs a throttled warning and is counted. ``reset_robot`` refuses a state that is
not finite or whose position lies outside ``|x|, |y| <= workspace_bound`` (success false,
the message names ``state``; the robot is unchanged).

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

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy,
                       qos_profile_sensor_data)
from rclpy.timer import Timer

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped

from og_interfaces_msgs.msg import (BeliefState, ControlCommand, RangeMeasurement,
                                    RobotInfo)
try:  # a ROS install has tf2_msgs; scripts/setup.sh builds a minimal one where it lacks
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - depends on the install
    TFMessage = None
from geometry_msgs.msg import TransformStamped
from og_interfaces_msgs.srv import ResetRobot

from og_planner.ros import conversions
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.scenarios import load_scenario
from og_planner.ros.field_values import flat, time_step_of
from og_planner.ros.node_runner import run_node
from og_planner.ros.parameters import ParameterError, declare, declare_parameters
from og_planner.ros.refusals import RefusalLog

from .settings import (RESET_PARAMETERS, SCENARIO_PARAMETER, SimRobotSettings,
                       describe_problem, parameter_specs, settings_from_parameters)
from og_planner.core.execution.simulation import Measurement, RobotSimulator, StepResult
from og_planner.core.models.geometry import yaw_to_quaternion

from .stepping import (CommandAction, check_command_bound, check_workspace, classify_command,
                       planar_pose)

NODE_NAME = 'sim_robot'

#: QoS of ``cmd``: reliable, volatile, depth 10.
CMD_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=10,
                     reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.VOLATILE)
#: QoS of ``ground_truth``: reliable, depth 10.
GROUND_TRUTH_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=10,
                              reliability=QoSReliabilityPolicy.RELIABLE)
#: QoS of ``robot_info``: latched (reliable, transient local, depth 1).
ROBOT_INFO_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1,
                            reliability=QoSReliabilityPolicy.RELIABLE,
                            durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
#: Seconds between two identical warnings of a kind.
WARN_THROTTLE_S = 1.0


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
    counters : dict of str to int
        ``commands_received``, ``commands_applied`` (timed mode: taken as the held
        command), ``commands_retransmitted``, ``commands_ignored`` (wrong step),
        ``commands_rejected`` (every refused command: malformed, above ``control_bound``,
        or leaving the workspace), ``commands_over_bound`` and ``steps_outside_workspace``
        (those two kinds of it), ``singular_steps`` (no measurement: state on a landmark),
        ``resets`` (service calls and problem-parameter changes).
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
            simulator = RobotSimulator(settings.problem, seed=settings.seed,
                                       simulate_noise=settings.simulate_noise)
        except ProblemError as err:
            raise SimRobotConfigError(f'invalid parameter: {err}') from None
        self._specs = self._params.specs
        self.settings: SimRobotSettings = settings
        self.simulator: RobotSimulator = simulator
        self.counters: Dict[str, int] = dict.fromkeys(
            ('commands_received', 'commands_applied', 'commands_retransmitted',
             'commands_ignored', 'commands_rejected', 'commands_over_bound',
             'steps_outside_workspace', 'singular_steps', 'resets'), 0)
        self._held_control = np.zeros(simulator.n_u)
        self._last_range: Optional[RangeMeasurement] = None
        self._last_pose: Optional[PoseStamped] = None
        self._last_singular = ''

        self._range_pub = self.create_publisher(RangeMeasurement, 'range', qos_profile_sensor_data)
        self._pose_pub = self.create_publisher(PoseStamped, 'ground_truth', GROUND_TRUTH_QOS)
        # The full true state with its step (evaluation only: NEES, bags); zero covariance.
        self._state_pub = self.create_publisher(BeliefState, 'ground_truth_state',
                                                GROUND_TRUTH_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # The true pose as TF frame_id -> sensor_frame_id (tf2's broadcaster QoS: depth 100).
        self._tf_pub = (self.create_publisher(TFMessage, '/tf', 100)
                        if TFMessage is not None else None)
        if self._tf_pub is None:
            self.get_logger().warning('tf2_msgs is not installed: the true pose is not '
                                      'published on /tf (ground_truth has it)')
        self._cmd_sub = self.create_subscription(ControlCommand, 'cmd', self._on_command, CMD_QOS)
        self._reset_srv = self.create_service(ResetRobot, 'reset_robot', self._on_reset)
        self._info_pub = self.create_publisher(RobotInfo, 'robot_info', ROBOT_INFO_QOS)
        self._info_revision = -1
        self._diag_timer = self.create_timer(1.0, self.publish_diagnostics)
        self._step_timer: Optional[Timer] = None
        self._configure_step_timer()

        self.add_post_set_parameters_callback(self._after_set_parameters)

        self._start_episode(self.simulator.state)
        # Serving reset_robot and stepping on cmd from here on: the ready signal.
        self.publish_robot_info()
        self.get_logger().info(
            f'true system ({self.get_parameter("scenario").value}): '
            f'{describe_problem(settings.problem)}; mode {settings.mode}'
            + (f' at {settings.rate_hz:g} Hz' if settings.mode == 'timed' else '')
            + f', seed {settings.seed}, noise {"on" if settings.simulate_noise else "off"}; '
            f'x_0 = {self.simulator.state.tolist()}')

    # -- parameters ----------------------------------------------------------------------
    def _load_scenario(self) -> PlanningProblem:
        try:
            declare(self, SCENARIO_PARAMETER)
            return load_scenario(self.get_parameter(SCENARIO_PARAMETER.name).value)
        except ProblemError as err:
            raise SimRobotConfigError(f'invalid parameter: {err}') from None

    def _after_set_parameters(self, parameters: List[Parameter]) -> None:
        """Apply the (validated) parameters: rebuild and reset, or switch the mode."""
        names = {p.name for p in parameters} & set(self._specs)
        if not names:
            return
        try:
            settings = settings_from_parameters(self._params.values(), self._scenario)
        except ProblemError as err:  # pragma: no cover - validated by the layer
            self.get_logger().error(f'parameters set but invalid: {err}')
            return
        old = self.settings
        self.settings = settings
        if names & set(RESET_PARAMETERS):
            self.simulator = RobotSimulator(settings.problem, seed=settings.seed,
                                            simulate_noise=settings.simulate_noise)
            self._held_control = np.zeros(self.simulator.n_u)
            self.counters['resets'] += 1
            self._start_episode(self.simulator.state)
            self.get_logger().warning(
                f'parameters {sorted(names & set(RESET_PARAMETERS))} changed: true system '
                f'rebuilt ({describe_problem(settings.problem)}) and reset with seed '
                f'{settings.seed}; x_0 = {self.simulator.state.tolist()}')
        elif 'simulate_noise' in names:
            self.simulator.simulate_noise = settings.simulate_noise
        if (settings.mode, settings.rate_hz) != (old.mode, old.rate_hz):
            if settings.mode == 'timed' and old.mode != 'timed':
                self._held_control = np.zeros(self.simulator.n_u)
            self._configure_step_timer()
            self.get_logger().info(
                f'mode {settings.mode}'
                + (f' at {settings.rate_hz:g} Hz' if settings.mode == 'timed' else ''))
        self.publish_robot_info()

    def _configure_step_timer(self) -> None:
        if self._step_timer is not None:
            self.destroy_timer(self._step_timer)
            self._step_timer = None
        if self.settings.mode == 'timed':
            self._step_timer = self.create_timer(1.0 / self.settings.rate_hz, self._on_step_timer)

    # -- commands and stepping -----------------------------------------------------------
    def _on_command(self, msg: ControlCommand) -> None:
        self.counters['commands_received'] += 1
        try:
            control = self.simulator.check_control(msg.values)
        except ProblemError as err:
            self._refuse_command(msg.step, f'rejected malformed command for step {msg.step}: '
                                 f'{err}')
            return
        try:
            control = check_command_bound(control, self.settings.problem.control_bound)
        except ProblemError as err:
            self.counters['commands_over_bound'] += 1
            self._refuse_command(msg.step, f'refused command for step {msg.step} (not '
                                 f'applied, the robot stays at step '
                                 f'{self.simulator.step_index}): {err}')
            return
        if self.settings.mode == 'timed':
            self._held_control = control
            self.counters['commands_applied'] += 1
            return
        current = self.simulator.step_index
        action = classify_command(current, int(msg.step))
        if action is CommandAction.APPLY:
            result = self._step_within_workspace(control, int(msg.step))
            if result is not None:
                self.counters['commands_applied'] += 1
                self._publish_step(result)
        elif action is CommandAction.RETRANSMISSION:
            self.counters['commands_retransmitted'] += 1
            self._republish()
        else:
            self.counters['commands_ignored'] += 1
            self.get_logger().warning(
                f'ignored command for step {msg.step}: the robot is at step {current} '
                f'(accepts step {current}, or {current - 1} as a retransmission)'
                if current >= 1 else
                f'ignored command for step {msg.step}: the robot is at step 0 (accepts step 0)',
                throttle_duration_sec=WARN_THROTTLE_S)

    def _refuse_command(self, step: int, message: str) -> None:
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
            self._refuse_command(step, f'refused command for step {step}: the step would '
                                 f'leave the workspace (not applied, the robot stays at step '
                                 f'{self.simulator.step_index}): {err}')
            return None
        self.simulator = trial
        return result

    def _on_step_timer(self) -> None:
        result = self._step_within_workspace(self._held_control, self.simulator.step_index)
        if result is not None:
            self._publish_step(result)

    def _publish_step(self, result: StepResult) -> None:
        stamp = self.get_clock().now().to_msg()
        self._last_pose = self._pose_msg(result.state, stamp)
        self._pose_pub.publish(self._last_pose)
        self._publish_tf(self._last_pose)
        self._publish_true_state(result.state, result.step, stamp)
        if result.measurement is None:
            self.counters['singular_steps'] += 1
            self._last_range = None
            self._last_singular = str(result.singularity)
            self.get_logger().warning(
                f'step {result.step}: no measurement published: {result.singularity}',
                throttle_duration_sec=WARN_THROTTLE_S)
            self.publish_diagnostics()
            return
        self._last_range = self._range_msg(result.measurement, stamp)
        self._range_pub.publish(self._last_range)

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
        try:
            given = list(request.state)
            if given:
                self.simulator.check_state(given)  # the length and finiteness first
                check_workspace(given, self.settings.workspace_bound)
            state = self.simulator.reset(given or None, seed=int(request.seed))
        except ProblemError as err:
            response.success = False
            response.message = f'reset refused: {err}'
            self.get_logger().warning(response.message)
            self.refusals.record('resets', response.message)
            self.publish_diagnostics()
            return response
        self._held_control = np.zeros(self.simulator.n_u)
        self.counters['resets'] += 1
        self._start_episode(state)
        response.success = True
        response.state = [float(v) for v in state]
        how = 'given' if len(request.state) else (
            'drawn from N(start_mean, initial_covariance)' if self.simulator.simulate_noise
            else 'start_mean (noise off)')
        seed = f'reseeded with {request.seed}' if request.seed >= 0 else 'generator kept'
        response.message = f'reset to step 0, state {how}, {seed}'
        self.get_logger().info(f'{response.message}: x_0 = {response.state}')
        return response

    def _start_episode(self, state: np.ndarray) -> None:
        """Step 0: forget the last outputs, publish the ground truth of x_0."""
        self._last_range = None
        self._last_singular = ''
        stamp = self.get_clock().now().to_msg()
        self._last_pose = self._pose_msg(state, stamp)
        self._pose_pub.publish(self._last_pose)
        self._publish_tf(self._last_pose)
        self._publish_true_state(state, 0, stamp)
        self.publish_diagnostics()

    def _publish_true_state(self, state: np.ndarray, step: int, stamp: Time) -> None:
        n = len(state)
        self._state_pub.publish(conversions.belief_to_msg(
            np.asarray(state, dtype=float), np.zeros((n, n)), step, stamp=stamp,
            frame_id=self.settings.frame_id))

    def _publish_tf(self, pose: PoseStamped) -> None:
        """Publish the true pose on ``/tf``: ``frame_id`` (parent) -> ``sensor_frame_id``."""
        if self._tf_pub is None:
            return
        tf = TransformStamped()
        tf.header = pose.header
        tf.child_frame_id = self.settings.sensor_frame_id
        p = pose.pose.position
        tf.transform.translation.x, tf.transform.translation.y = p.x, p.y
        tf.transform.translation.z = p.z
        tf.transform.rotation = pose.pose.orientation
        self._tf_pub.publish(TFMessage(transforms=[tf]))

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
        return conversions.measurement_to_msg(
            measurement.step, measurement.model, measurement.landmark_ids, measurement.values,
            measurement.variances, stamp=stamp, frame_id=self.settings.sensor_frame_id)

    def diagnostic_status(self) -> DiagnosticStatus:
        """Build the node's :class:`DiagnosticStatus` (level WARN after singular steps)."""
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: simulation'
        status.hardware_id = self.get_fully_qualified_name()
        warn = self.counters['singular_steps'] > 0
        status.level = DiagnosticStatus.WARN if warn else DiagnosticStatus.OK
        status.message = (f'{self.counters["singular_steps"]} step(s) on a landmark without a '
                          'measurement' if warn else 'ok')
        entries = {
            'step': self.simulator.step_index,
            'mode': self.settings.mode,
            'rate_hz': self.settings.rate_hz,
            'simulate_noise': self.simulator.simulate_noise,
            'seed': self.settings.seed,
            'motion_model': self.settings.problem.motion_model,
            'observation_model': self.settings.problem.observation_model,
            **self.counters,
            'last_singularity': self._last_singular,
            **self.refusals.values(),
        }
        status.values = [KeyValue(key=k, value=str(v)) for k, v in entries.items()]
        return status

    def robot_info(self) -> RobotInfo:
        """Build the node's current :class:`RobotInfo` (``ready`` true, the current revision)."""
        problem = self.settings.problem
        msg = RobotInfo()
        msg.header.stamp = self.get_clock().now().to_msg()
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
        return msg

    def publish_robot_info(self) -> None:
        """Publish ``robot_info`` (latched) with the next revision."""
        self._info_revision += 1
        self._info_pub.publish(self.robot_info())

    def publish_diagnostics(self) -> None:
        """Publish the diagnostics now (also done at 1 Hz, after resets and singular steps)."""
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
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
