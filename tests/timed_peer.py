"""A small timed robot for the cross-process test of the tracker's timed mode.

``python timed_peer.py <model> <seconds> [late] [sim_time]`` (``model``: single_integrator,
unicycle or unicycle_range_bearing): a node
``timed_peer`` that behaves as a base driver in timed mode, with the core's model and no noise:

- subscribes ``cmd_vel`` (``geometry_msgs/msg/TwistStamped``) and integrates the twist it
  received last at 100 Hz over the elapsed time (the core model over part of a step,
  :meth:`MotionModel.partial`; single integrator ``u = (linear.x, linear.y) * step``,
  unicycle ``(v, omega) = (linear.x, angular.z)``);
- publishes ``range`` (``RangeMeasurement``, every beacon, ``kinds`` filled, stamped with
  the sample time) at 10 Hz, bearings at 5 Hz when the model has bearing rows,
  ``odom`` (``nav_msgs/msg/Odometry``, frame ``odom``, the exact pose and twist) at 50 Hz,
  ``ground_truth_state`` (``BeliefState``, stamped) at 100 Hz and ``robot_info`` (latched,
  mode ``timed``) once.

With ``late`` every third range message is published 0.15 s after its sample (its stamp
unchanged: late, inside the tracker's history) and one, after the third command, is
stamped 2 s in the past (older than the history: refused). Prints ``ready`` when its
endpoints exist; exits after ``seconds``. :func:`problem` is the planning problem of each
model (the test plans with the same one). With ``sim_time`` it publishes ``/clock``
(``rosgraph_msgs/msg/Clock``, 100 Hz) starting at :data:`SIM_START` s and stamps everything
with that clock.
"""
import sys
import time

import numpy as np
import rclpy
import rclpy.duration
import rclpy.time
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data

from og_interfaces_msgs.msg import BeliefState, Landmark, RangeMeasurement, RobotInfo

from og_planner.core.models.geometry import yaw_to_quaternion
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.scenarios import load_scenario
from og_planner.ros.field_values import flat

#: The tracker's control rate in the test [Hz] (the unicycle's dt is its inverse).
CONTROL_RATE = 20.0
#: The simulated clock's start [s] (option ``sim_time``).
SIM_START = 1000.0
#: Steps of the unicycle plan (dt = 1 / CONTROL_RATE: 2 s).
UNICYCLE_STEPS = 40
#: Rates of the peer [Hz].
SIM_RATE, RANGE_RATE, BEARING_RATE, ODOM_RATE = 100.0, 10.0, 5.0, 50.0

LATCHED = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                      durability=QoSDurabilityPolicy.VOLATILE)


def problem(motion_model: str) -> PlanningProblem:
    """Return the planning problem of the test for ``motion_model``.

    ``single_integrator`` (paper_range), ``unicycle`` (range) or ``unicycle_range_bearing``
    (a range and a heading-relative bearing of every beacon).
    """
    if motion_model == 'single_integrator':
        return load_scenario('paper_range').validate()
    bearing = motion_model == 'unicycle_range_bearing'
    dt = 1.0 / CONTROL_RATE
    controls = np.tile([0.5, 0.3], (UNICYCLE_STEPS, 1))
    from og_planner.core.models.motion_model import Unicycle
    end = Unicycle(dt).rollout(np.zeros(3), controls)[-1]
    return PlanningProblem(
        start_mean=np.zeros(3), initial_covariance=np.diag([0.01, 0.01, 0.005]),
        goal=end[:2], goal_radius=0.2, horizon=UNICYCLE_STEPS, control_bound=1.0,
        control_weight=np.zeros((2, 2)), process_noise=np.diag([1e-4, 1e-4, 1e-5]),
        measurement_noise=0.004, motion_model='unicycle',
        observation_model='range_bearing' if bearing else 'range',
        bearing_noise=0.003 if bearing else 0.0,
        landmarks=np.array([[1.0, 2.0], [3.0, -1.0], [-1.0, 1.0]]),
        landmark_ids=np.array([0, 1, 2]), initial_controls=controls,
        motion_params={'dt': dt}, name='timed_unicycle').validate()


def control_rate(motion_model: str) -> float:
    """Return the tracker's control rate of the test [Hz]: 20 (the unicycle's 1 / dt)."""
    return CONTROL_RATE


def _robot_info(p: PlanningProblem, stamp) -> RobotInfo:
    motion = p.motion()
    msg = RobotInfo(ready=True, revision=0, mode='timed', motion_model=p.motion_model,
                    state_dim=motion.n_x, control_dim=motion.n_u,
                    observation_model=p.observation_model, workspace_bound=100.0,
                    measurement_noise=float(p.measurement_noise),
                    distance_noise_coeff=float(p.distance_coeff),
                    process_noise=flat(p.process_noise), start_mean=flat(p.start_mean),
                    initial_covariance=flat(p.initial_covariance),
                    control_bound=float(p.control_bound),
                    time_step=float(p.motion_params.get('dt', 0.0)),
                    bearing_noise=float(p.bearing_noise))
    msg.header.stamp, msg.header.frame_id = stamp, 'map'
    for lid, pos in zip(p.landmark_ids, p.landmarks):
        lm = Landmark(id=int(lid))
        lm.position.x, lm.position.y = float(pos[0]), float(pos[1])
        msg.landmarks.append(lm)
    return msg


class TimedPeer:
    """The node (module docstring)."""

    def __init__(self, motion_model: str, late: bool = False, sim_time: bool = False) -> None:
        self.problem = p = problem(motion_model)
        motion_model = p.motion_model
        self.motion, self.obs = p.motion(), p.observation()
        self.step = self.motion.step_duration(control_rate(motion_model))
        self.node = node = rclpy.create_node('timed_peer')
        self.x = np.array(p.start_mean, dtype=float)
        self.u = np.zeros(self.motion.n_u)
        self.twist = (0.0, 0.0, 0.0)
        self.integrations = 0
        self.late, self.measurements, self.pending = late, 0, []
        self.commands = 0
        self.sent_old = False
        self.last = time.monotonic()
        self.kinds = [str(k) for k in getattr(self.obs, 'row_kinds', [p.observation_model] *
                                               self.obs.n_z)]
        self.landmarks = [int(p.landmark_ids[int(i)]) for i in getattr(
            self.obs, 'row_landmarks', range(self.obs.n_z))]
        node.create_subscription(TwistStamped, 'cmd_vel', self.on_cmd, RELIABLE)
        self.range_pub = node.create_publisher(RangeMeasurement, 'range',
                                               qos_profile_sensor_data)
        self.odom_pub = node.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        self.truth_pub = node.create_publisher(BeliefState, 'ground_truth_state', RELIABLE)
        self.info_pub = node.create_publisher(RobotInfo, 'robot_info', LATCHED)
        self.info_pub.publish(_robot_info(p, node.get_clock().now().to_msg()))
        node.create_timer(1.0 / SIM_RATE, self.integrate)
        node.create_timer(1.0 / RANGE_RATE, lambda: self.measure('range'))
        if 'bearing' in self.kinds:
            node.create_timer(1.0 / BEARING_RATE, lambda: self.measure('bearing'))
        node.create_timer(1.0 / ODOM_RATE, self.publish_odom)
        node.create_timer(0.01, self.publish_pending)
        self.sim_time, self.started = sim_time, time.monotonic()
        if sim_time:
            from rosgraph_msgs.msg import Clock
            self.clock_pub = node.create_publisher(Clock, '/clock', 10)
            node.create_timer(0.01, lambda: self.clock_pub.publish(Clock(clock=self.now())))

    def now(self):
        """Return the stamp of now: the node's clock, or the simulated one (``sim_time``)."""
        if not self.sim_time:
            return self.node.get_clock().now().to_msg()
        t = SIM_START + time.monotonic() - self.started
        return rclpy.time.Time(nanoseconds=int(t * 1e9)).to_msg()

    def on_cmd(self, msg: TwistStamped) -> None:
        self.integrate()  # up to now with the previous command
        self.commands += 1
        t = msg.twist
        self.twist = (t.linear.x, t.linear.y, t.angular.z)
        if self.motion.name == 'unicycle':
            self.u = np.array([t.linear.x, t.angular.z])
        else:
            self.u = np.array([t.linear.x, t.linear.y]) * self.step

    def integrate(self) -> None:
        now = time.monotonic()
        fraction, self.last = (now - self.last) / self.step, now
        while fraction > 1e-12:
            piece = min(1.0, fraction)
            self.x = self.motion.partial(piece).f(self.x, self.u)
            fraction -= piece
        self.integrations += 1
        truth = BeliefState(step=self.integrations, mean=flat(self.x),
                            covariance=[0.0] * (self.x.size ** 2))
        truth.header.stamp, truth.header.frame_id = self.now(), 'map'
        self.truth_pub.publish(truth)

    def measure(self, kind: str) -> None:
        self.integrate()
        rows = [r for r, k in enumerate(self.kinds) if k == kind]
        msg = RangeMeasurement(step=self.integrations, model=self.problem.observation_model,
                               kinds=[kind] * len(rows),
                               landmark_ids=[self.landmarks[r] for r in rows],
                               values=flat(self.obs.h(self.x)[rows]), variances=[0.0] * len(rows))
        now = rclpy.time.Time.from_msg(self.now())
        msg.header.stamp, msg.header.frame_id = now.to_msg(), 'base_link'
        self.measurements += 1
        if self.late and not self.sent_old and self.commands >= 3:
            self.sent_old = True
            old = RangeMeasurement(step=msg.step, model=msg.model, kinds=msg.kinds,
                                   landmark_ids=msg.landmark_ids, values=msg.values,
                                   variances=msg.variances)
            old.header.stamp = (now - rclpy.duration.Duration(seconds=2.0)).to_msg()
            old.header.frame_id = 'base_link'
            self.range_pub.publish(old)
        if self.late and self.measurements % 3 == 0:
            self.pending.append((time.monotonic() + 0.15, msg))
        else:
            self.range_pub.publish(msg)

    def publish_pending(self) -> None:
        now = time.monotonic()
        due = [m for t, m in self.pending if t <= now]
        self.pending = [(t, m) for t, m in self.pending if t > now]
        for msg in due:
            self.range_pub.publish(msg)

    def publish_odom(self) -> None:
        self.integrate()
        msg = Odometry()
        msg.header.stamp, msg.header.frame_id = self.now(), 'odom'
        msg.child_frame_id = 'base_link'
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(self.x[0]), float(self.x[1])
        yaw = float(self.x[2]) if self.x.size > 2 else 0.0
        q = msg.pose.pose.orientation
        q.x, q.y, q.z, q.w = yaw_to_quaternion(yaw)
        t = msg.twist.twist
        t.linear.x, t.linear.y, t.angular.z = self.twist
        self.odom_pub.publish(msg)


def main() -> int:
    motion_model, seconds = sys.argv[1], float(sys.argv[2])
    rclpy.init()
    peer = TimedPeer(motion_model, late='late' in sys.argv[3:],
                     sim_time='sim_time' in sys.argv[3:])
    print('ready', flush=True)
    end = time.monotonic() + seconds
    try:
        while rclpy.ok() and time.monotonic() < end:
            rclpy.spin_once(peer.node, timeout_sec=0.005)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    peer.node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
