"""The simulated robot's odometry on ``/tf`` (issue 9 conventions, issue 17 frames).

``sim_robot_node`` (the installed executable, its own process) publishes
``tf2_msgs/TFMessage`` on ``/tf`` at each reset and lockstep step: one transform from
``odom_frame_id`` (``odom``) to ``sensor_frame_id`` (``base_link``) equal to the pose of
``odom`` (nav_msgs/Odometry) of the same stamp, the ground truth's; the true pose itself is
never on TF (REP-105: ``map -> odom`` is the estimator's). Frame names come from the robot's
parameters. Where no ROS install provides tf2_msgs, ``scripts/setup.sh`` builds the minimal
vendored one (``third_party/tf2_msgs``), whose type hash must equal upstream Jazzy's.
"""
import os
from pathlib import Path

import pytest

pytest.importorskip('og_interfaces_msgs.srv')
pytest.importorskip('tf2_msgs.msg')

import tf2_msgs.msg as tf2_msgs_msg
import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, QoSReliabilityPolicy

from og_interfaces_msgs.msg import BeliefState, ControlCommand
from og_interfaces_msgs.srv import ResetRobot
from og_planner.ros.processes import start_node, wait_until

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'og_planner' / 'config' / 'paper_range_squared.yaml'
#: Upstream Jazzy's tf2_msgs/msg/TFMessage (``ros2 topic info -v /tf`` on a Jazzy install).
JAZZY_TFMESSAGE_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'
RELIABLE = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE)


def test_tfmessage_type_hash_is_upstream_jazzys(ros_context):
    node = rclpy.create_node('tf_hash_probe', context=ros_context)
    try:
        pub = node.create_publisher(tf2_msgs_msg.TFMessage, '/tf_hash_probe', 1)
        info = node.get_publishers_info_by_topic('/tf_hash_probe')
        assert [str(i.topic_type_hash) for i in info] == [JAZZY_TFMESSAGE_HASH]
        node.destroy_publisher(pub)
    finally:
        node.destroy_node()


def test_vendored_definition_is_upstreams():
    text = (ROOT / 'third_party' / 'tf2_msgs' / 'msg' / 'TFMessage.msg').read_text()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith('#')]
    assert lines == ['geometry_msgs/TransformStamped[] transforms']


@pytest.mark.parametrize('frames', [None, ('world', 'wheels', 'robot')],
                         ids=['default', 'custom'])
def test_tf_carries_the_odometry(frames, ros_context, ros_domain_id, node_processes,
                                 tmp_path):
    args = ['--ros-args', '--params-file', str(CONFIG)]
    if frames:
        args += ['-p', f'frame_id:={frames[0]}', '-p', f'odom_frame_id:={frames[1]}',
                 '-p', f'sensor_frame_id:={frames[2]}']
    world, parent, child = frames or ('map', 'odom', 'base_link')
    robot = start_node('sim_robot', 'sim_robot_node', ros_domain_id, args,
                       log_path=tmp_path / 'sim_robot.log')
    node_processes.append(robot)

    node = rclpy.create_node('tf_test', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    tfs, poses, states, odoms = [], [], [], []
    node.create_subscription(tf2_msgs_msg.TFMessage, '/tf', tfs.append, RELIABLE)
    node.create_subscription(Odometry, 'odom', odoms.append, RELIABLE)
    node.create_subscription(PoseStamped, 'ground_truth', poses.append, RELIABLE)
    node.create_subscription(BeliefState, 'ground_truth_state', states.append, RELIABLE)
    cmd = node.create_publisher(ControlCommand, 'cmd', 10)
    reset = node.create_client(ResetRobot, 'reset_robot')

    def spin_until(predicate, what, timeout=30.0):
        def check():
            if not robot.running():
                raise AssertionError(f'sim_robot_node exited: {robot.output()[-1500:]}')
            executor.spin_once(timeout_sec=0.02)
            return predicate()
        return wait_until(check, timeout, what=what)

    try:
        spin_until(lambda: reset.service_is_ready() and cmd.get_subscription_count() > 0
                   and node.count_publishers('/tf') > 0
                   and node.count_publishers('ground_truth') > 0, 'the robot')
        spin_until(lambda: (node.get_publishers_info_by_topic('/tf') and all(
            i.node_name == 'sim_robot' for i in node.get_publishers_info_by_topic('/tf'))),
            'the /tf publisher')
        future = reset.call_async(ResetRobot.Request(seed=3))
        executor.spin_until_future_complete(future, timeout_sec=30.0)
        assert future.done() and future.result().success, future.result()
        x0 = list(future.result().state)
        tfs.clear(), poses.clear(), states.clear(), odoms.clear()
        # Step 0 -> 1: the reset's messages may arrive before the clears above or after;
        # step 1's are published only after this command.
        cmd.publish(ControlCommand(step=0, values=[0.2, 0.3]))
        spin_until(lambda: any(s.step == 1 for s in states) and len(tfs) >= 1
                   and _match(tfs, odoms, states, 1) is not None, 'step 1 on /tf')
        tf, odom, state = _match(tfs, odoms, states, 1)
        assert len(tf.transforms) == 1
        t = tf.transforms[0]
        assert (t.header.frame_id, t.child_frame_id) == (parent, child)
        assert (odom.header.frame_id, odom.child_frame_id) == (parent, child)
        assert t.header.stamp == odom.header.stamp == state.header.stamp
        p = odom.pose.pose.position
        assert (t.transform.translation.x, t.transform.translation.y,
                t.transform.translation.z) == (p.x, p.y, p.z)
        # The odometry dead-reckons the command from the identity (not the noisy truth).
        assert (p.x, p.y) == pytest.approx((0.2, 0.3), abs=1e-15)
        o, r = odom.pose.pose.orientation, t.transform.rotation
        assert (r.x, r.y, r.z, r.w) == (o.x, o.y, o.z, o.w)
        assert list(state.mean) != x0  # it moved
        assert state.header.frame_id == world
        # The truth is never on TF: no transform names the map frame.
        assert not any(tr.header.frame_id == world or tr.child_frame_id == world
                       for m in tfs for tr in m.transforms)
    finally:
        executor.shutdown()
        node.destroy_node()


def _match(tfs, odoms, states, step):
    """Return the /tf message, odometry and true state of ``step`` (matched by stamp), or None."""
    state = next((s for s in states if s.step == step), None)
    if state is None:
        return None
    stamp = state.header.stamp
    odom = next((o for o in odoms if o.header.stamp == stamp), None)
    tf = next((m for m in tfs if m.transforms and m.transforms[0].header.stamp == stamp), None)
    return None if odom is None or tf is None else (tf, odom, state)


def test_without_tf2_msgs_the_robot_says_so_once(ros_context, ros_domain_id, node_processes,
                                                 tmp_path):
    """Hide tf2_msgs: the robot runs, publishes no /tf and says so once.

    A package of that name that fails to import comes first on the path.
    """
    fake = tmp_path / 'hide' / 'tf2_msgs'
    fake.mkdir(parents=True)
    (fake / '__init__.py').write_text('raise ImportError("hidden by the test")\n')
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(fake.parent), env.get('PYTHONPATH', '')])
    robot = start_node('sim_robot', 'sim_robot_node', ros_domain_id,
                       ['--ros-args', '--params-file', str(CONFIG)],
                       log_path=tmp_path / 'sim_robot.log', env=env)
    node_processes.append(robot)
    node = rclpy.create_node('tf_absent_test', context=ros_context)
    try:
        wait_until(lambda: not robot.running() or (
            node.count_publishers('ground_truth') > 0
            and 'not published on /tf' in robot.output()), 30.0, what='the robot and its log')
        assert robot.running(), robot.output()[-1500:]
        assert node.count_publishers('/tf') == 0
        assert robot.output().count('odom -> base_link is not published on /tf') == 1
    finally:
        node.destroy_node()
