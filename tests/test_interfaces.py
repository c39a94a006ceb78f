"""Every og_interfaces_msgs type imports from the built workspace and round-trips CDR."""
import importlib

import pytest

rclpy_serialization = pytest.importorskip('rclpy.serialization')

MESSAGES = ['Landmark', 'Obstacle', 'PlanningProblem', 'BeliefState', 'BeliefComponent',
            'BeliefTrajectory', 'RangeMeasurement', 'ControlCommand']
SERVICES = ['Plan', 'ResetRobot']
ACTIONS = ['Execute', 'PlanTrajectory']


def _all_types():
    msg = importlib.import_module('og_interfaces_msgs.msg')
    srv = importlib.import_module('og_interfaces_msgs.srv')
    act = importlib.import_module('og_interfaces_msgs.action')
    types = [getattr(msg, name) for name in MESSAGES]
    for name in SERVICES:
        cls = getattr(srv, name)
        types += [cls.Request, cls.Response]
    for name in ACTIONS:
        cls = getattr(act, name)
        types += [cls.Goal, cls.Result, cls.Feedback,
                  cls.Impl.SendGoalService.Request, cls.Impl.GetResultService.Response,
                  cls.Impl.FeedbackMessage]
    return types


def _sample_problem():
    from og_interfaces_msgs.msg import Landmark, PlanningProblem
    p = PlanningProblem()
    p.start_mean = [-1.5, -0.5]
    p.initial_covariance = [0.025, 0.002, 0.002, 0.025]
    p.goal = [-1.0, 2.25]
    p.goal_radius = 0.1
    p.horizon = 7
    p.control_bound = 0.8
    p.control_weight = [0.0, 0.0, 0.0, 0.0]
    p.process_noise = [0.3, 0.0, 0.0, 0.1]
    p.measurement_noise = 0.1
    p.distance_noise_coeff = 0.0
    p.motion_model = 'single_integrator'
    p.observation_model = 'range_squared'
    for i, (x, y) in enumerate([(0.2, 0.0), (0.5, 0.3), (2.0, 1.0)]):
        lm = Landmark()
        lm.id = i
        lm.position.x, lm.position.y = x, y
        p.landmarks.append(lm)
    from og_interfaces_msgs.msg import Obstacle
    p.obstacles = [Obstacle(type=Obstacle.DISC, center_x=0.1, center_y=1.0 / 3.0, radius=0.2),
                   Obstacle(type=Obstacle.POLYGON, vertices=[0.0, 3.0, 1.0, 3.0, 0.5, 3.1])]
    p.robot_radius, p.collision_probability = 0.05, 0.01
    return p


def _sample_trajectory():
    from og_interfaces_msgs.msg import BeliefState, BeliefTrajectory
    traj = BeliefTrajectory()
    traj.header.frame_id = 'map'
    traj.problem = _sample_problem()
    traj.objective = 'og'
    traj.og_measure = 'condition_number'
    traj.state_dim, traj.control_dim = 2, 2
    for t in range(8):
        b = BeliefState()
        b.header.frame_id = 'map'
        b.step = t
        b.mean = [0.1 * t, -0.2 * t]
        b.covariance = [0.1 + t, 0.01, 0.01, 0.2 + t]
        traj.beliefs.append(b)
    traj.controls = [0.05 * i for i in range(14)]
    return traj


@pytest.mark.parametrize('cls', _all_types(), ids=lambda c: c.__module__ + '.' + c.__name__)
def test_default_instances_round_trip(cls):
    msg = cls()
    data = rclpy_serialization.serialize_message(msg)
    assert isinstance(data, bytes) and len(data) > 0
    assert rclpy_serialization.deserialize_message(data, cls) == msg


def test_filled_messages_round_trip():
    from og_interfaces_msgs.action import Execute
    from og_interfaces_msgs.msg import ControlCommand, RangeMeasurement
    from og_interfaces_msgs.srv import Plan, ResetRobot

    traj = _sample_trajectory()
    req = Plan.Request(problem=_sample_problem(), objective='tlqg', og_measure='',
                       initial_guess=[0.1] * 14, max_iterations=50, time_limit=1.5)
    resp = Plan.Response(success=True, message='ok', trajectory=traj, objective_value=1.25,
                         sum_trace_covariance=2.5, solver_status='converged', iterations=12,
                         solve_time=0.004)
    meas = RangeMeasurement(step=3, model='range', landmark_ids=[0, 2], values=[1.0, 2.0],
                            variances=[0.015, 0.015])
    meas.header.frame_id = 'base_link'
    cmd = ControlCommand(step=2, values=[0.3, -0.1])
    goal = Execute.Goal(plan=traj)
    result = Execute.Result(success=False, message='aborted', executed_beliefs=traj.beliefs[:3],
                            planned_traces=[1.0, 2.0], executed_traces=[1.5])
    feedback = Execute.Feedback(step=4, estimate=traj.beliefs[4], planned_trace=0.5,
                                executed_trace=0.6)
    reset_req = ResetRobot.Request(state=[1.0, 2.0], seed=7)
    reset_resp = ResetRobot.Response(success=True, message='', state=[1.0, 2.0])
    for msg in (req, resp, meas, cmd, goal, result, feedback, reset_req, reset_resp, traj):
        data = rclpy_serialization.serialize_message(msg)
        back = rclpy_serialization.deserialize_message(data, type(msg))
        assert back == msg, type(msg)
    # Row-major matrices keep their order through the wire.
    back = rclpy_serialization.deserialize_message(
        rclpy_serialization.serialize_message(traj), type(traj))
    assert list(back.beliefs[3].covariance) == [3.1, 0.01, 0.01, 3.2]
    assert back.problem.landmarks[2].position.x == 2.0


def test_empty_plan_request_means_defaults():
    """An empty request (what `ros2 service call ... "{}"` sends) has every field empty/zero."""
    from og_interfaces_msgs.srv import Plan
    req = Plan.Request()
    assert req.objective == '' and req.og_measure == ''
    assert len(req.problem.start_mean) == 0 and req.problem.horizon == 0
    assert len(req.initial_guess) == 0 and req.max_iterations == 0
