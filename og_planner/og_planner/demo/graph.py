"""The demo graph as a ROS client: the nodes across processes, plan, execute, record.

:class:`DemoGraph` starts the three installed executables — ``planner_node`` and
``tracker_node`` (og_planner) and ``sim_robot_node`` (sim_robot) — on a leased
``ROS_DOMAIN_ID`` with discovery on localhost, optionally ``recorder_node`` too, and an
in-process :class:`DemoClient` (the plan and reset service clients and the execute action
client, with the readiness handshake of a client). :func:`run_plans` plans and executes
each plan, giving :class:`ExecutedPlan` records; :func:`write_params_file` writes the
parameter YAML the nodes read. Used by ``og-demo`` (:mod:`og_planner.demo.cli`), the
cross-process tests and the benchmarks; rclpy is imported only when a graph is built.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional, Sequence

__all__ = ['DEFAULT_PLANS', 'DemoClient', 'DemoGraph', 'ExecutedPlan', 'run_plans',
           'write_params_file']

#: Plans the demo asks for: (label, objective, measure): the paper's three (the initial
#: path, the OG plan with the condition number, T-LQG) and the linearization-aware plan
#: (docs/LINEARIZATION_AWARE.md), executed with the filter its trajectory names.
DEFAULT_PLANS = (('initial', 'initial', ''), ('og', 'og', 'condition_number'),
                 ('tlqg', 'tlqg', ''), ('lin_aware', 'lin_aware', ''))


@dataclass
class ExecutedPlan:
    """One plan and its execution, as plain data (JSON-able).

    ``filter`` is the filter the plan's covariances assume (``BeliefTrajectory.filter``),
    ``executed_filter`` the one the tracker ran (``Execute.Result.filter``), ``plan_id``
    the planner's id of the plan (``BeliefTrajectory.plan_id``).
    """

    label: str
    objective: str
    measure: str
    success: bool
    message: str
    solver_status: str
    iterations: int
    solve_time: float
    objective_value: float
    planned_sum_trace: float
    planned_traces: List[float] = field(default_factory=list)
    executed_traces: List[float] = field(default_factory=list)
    executed_success: bool = False
    executed_message: str = ''
    planned_states: List[List[float]] = field(default_factory=list)
    executed_means: List[List[float]] = field(default_factory=list)
    controls: List[List[float]] = field(default_factory=list)
    seed: int = 0
    filter: str = ''
    executed_filter: str = ''
    plan_id: str = ''
    #: Why the execution's verdict failed (``Execute.Result.verdict_reasons``): the graph
    #: worked, the filter was inconsistent or the estimate ended outside the goal ball.
    verdict_reasons: List[str] = field(default_factory=list)
    executed_steps: int = 0
    #: Replans of the execution (``Execute.Result.replans``, ``replan_failures``) and the
    #: revision it ended on.
    replans: int = 0
    replan_failures: int = 0
    revision: int = 0

    @property
    def graph_ok(self) -> bool:
        """True when the plan was made and executed to its end through the graph.

        An execution whose verdict failed (:attr:`verdict_reasons`) ran every step: a
        finding about the plan and the filter, not a failure of the graph.
        """
        return bool(self.success and (self.executed_success or (
            self.verdict_reasons and self.executed_steps == len(self.planned_traces) - 1)))

    @property
    def executed_sum_trace(self) -> float:
        """Σ_{t=1}^{K} tr P_t of the executed EKF (t = 0 is the shared prior)."""
        return float(sum(self.executed_traces[1:]))


def write_params_file(problem, path: Path, node_sections: Optional[dict] = None) -> Path:
    """Write a ROS parameter YAML for ``problem``.

    The problem goes under ``/**`` (every node) and ``node_sections``
    (``{node_name: {param: value}}``) under ``/**/<node_name>`` (the node in any namespace;
    later sections win) — what ``--params-file`` reads.
    """
    import yaml

    from og_planner.ros.problem_parameters import problem_to_parameters

    doc = {'/**': {'ros__parameters': problem_to_parameters(problem)}}
    for node, values in (node_sections or {}).items():
        doc[f'/**/{node}'] = {'ros__parameters': dict(values)}
    path = Path(path)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


class DemoClient:
    """The ROS side of the demo: plan-service client, reset client and action client.

    :meth:`wait_for_graph` is the readiness handshake of a client: the plan and reset
    services, the execute action server, the robot's ready signal (``robot_info``,
    latched) and the tracker's /diagnostics saying it has it too (``robot ready``: so that
    the tracker checks goals against the robot), all bounded by ``timeout`` s; a wait that
    times out says what it waited for.
    """

    def __init__(self, context, timeout: float) -> None:
        import rclpy
        from rclpy.action import ActionClient

        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from diagnostic_msgs.msg import DiagnosticArray

        from og_interfaces_msgs.action import Execute
        from og_interfaces_msgs.msg import RobotInfo
        from og_interfaces_msgs.srv import Plan, ResetRobot

        self._rclpy = rclpy
        self.timeout = timeout
        from rclpy.executors import SingleThreadedExecutor
        self.node = rclpy.create_node('og_demo', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.plan_client = self.node.create_client(Plan, 'plan')
        self.reset_client = self.node.create_client(ResetRobot, 'reset_robot')
        self.execute_client = ActionClient(self.node, Execute, 'execute')
        self._Plan, self._ResetRobot, self._Execute = Plan, ResetRobot, Execute
        #: The robot's latest ``robot_info`` (latched: the ready signal), ``None`` before.
        self.robot_info = None
        self._robot_info_sub = self.node.create_subscription(
            RobotInfo, 'robot_info', self._on_robot_info,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))

        #: The tracker's latest /diagnostics values (``{key: value}``), ``{}`` before.
        self.tracker_status: dict = {}
        self._diagnostics_sub = self.node.create_subscription(
            DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)

    def _on_robot_info(self, msg) -> None:
        self.robot_info = msg

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name.endswith(': EKF tracker'):
                self.tracker_status = {kv.key: kv.value for kv in status.values}

    def wait_for_graph(self) -> None:
        """Wait (bounded by ``timeout`` in all) for the services, the action and the robot.

        The plan and reset services, the execute action server and a ``robot_info`` with
        ``ready`` true; ``TimeoutError`` naming what was missing otherwise.
        """
        end = time.monotonic() + self.timeout
        for name, ready in (('the plan service "plan"', self.plan_client.wait_for_service),
                            ('the reset_robot service', self.reset_client.wait_for_service),
                            ('the execute action server',
                             self.execute_client.wait_for_server)):
            if not ready(timeout_sec=max(0.1, end - time.monotonic())):
                raise TimeoutError(f'waited {self.timeout:.0f} s for {name}: not available '
                                   '(are the nodes running on this ROS_DOMAIN_ID?)')
        info = self.wait_for_robot(max(0.1, end - time.monotonic()))
        self.wait_for_tracker(info.revision, max(0.1, end - time.monotonic()))

    def wait_for_tracker(self, revision: int, timeout: Optional[float] = None) -> None:
        """Spin until the tracker's /diagnostics report the robot ready (bounded).

        Ready: ``robot ready`` true and ``robot info revision`` >= ``revision``.
        """
        timeout = self.timeout if timeout is None else timeout
        end = time.monotonic() + timeout

        def ready() -> bool:
            status = self.tracker_status
            got = status.get('robot info revision', '')
            return status.get('robot ready') == 'true' and got.isdigit() and int(got) >= revision
        while not ready():
            remaining = end - time.monotonic()
            if remaining <= 0.0:
                last = {k: self.tracker_status.get(k)
                        for k in ('robot ready', 'robot info revision')}
                raise TimeoutError(
                    f'waited {timeout:.0f} s for the tracker to report the robot ready '
                    f'(/diagnostics "robot ready", revision >= {revision}); last: {last}')
            self.executor.spin_once(timeout_sec=min(0.05, remaining))

    def wait_for_robot(self, timeout: Optional[float] = None):
        """Spin until the robot's ``robot_info`` says ready; return it (bounded)."""
        timeout = self.timeout if timeout is None else timeout
        end = time.monotonic() + timeout
        while not (self.robot_info is not None and self.robot_info.ready):
            remaining = end - time.monotonic()
            if remaining <= 0.0:
                got = ('nothing' if self.robot_info is None
                       else f'revision {self.robot_info.revision} with ready = false')
                raise TimeoutError(f'waited {timeout:.0f} s for the robot\'s ready signal '
                                   f'("robot_info", latched): got {got}')
            self.executor.spin_once(timeout_sec=min(0.05, remaining))
        return self.robot_info

    def _wait(self, future, what: str, timeout: Optional[float] = None):
        self.executor.spin_until_future_complete(future, timeout_sec=timeout or self.timeout)
        if not future.done():
            raise TimeoutError(f'no answer to {what} within {timeout or self.timeout:.0f} s')
        return future.result()

    def plan(self, objective: str, measure: str = ''):
        """Call ``plan`` with an otherwise empty request (the node's default problem)."""
        request = self._Plan.Request(objective=objective, og_measure=measure)
        return self._wait(self.plan_client.call_async(request), f'plan ({objective})')

    def reset(self, seed: int):
        """Reset the simulated robot, drawing its true initial state with ``seed``."""
        response = self._wait(self.reset_client.call_async(self._ResetRobot.Request(seed=seed)),
                              'reset_robot')
        if not response.success:
            raise RuntimeError(f'reset_robot refused: {response.message}')
        return response

    def execute(self, trajectory):
        """Execute a plan; return the action result (bounded wait)."""
        goal = self._Execute.Goal(plan=trajectory)
        handle = self._wait(self.execute_client.send_goal_async(goal), 'execute goal')
        if not handle.accepted:
            raise RuntimeError('the tracker rejected the execute goal (its log and '
                               '/diagnostics "last rejected goal" say why)')
        wrapped = self._wait(handle.get_result_async(), 'execute result',
                             timeout=self.timeout + 5.0 * (len(trajectory.beliefs) + 1))
        return wrapped.result

    def destroy(self) -> None:
        """Destroy the action client, the executor and the node."""
        self.execute_client.destroy()
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def run_plans(client: DemoClient, plans=DEFAULT_PLANS, seed: int = 0) -> List[ExecutedPlan]:
    """Plan and execute each of ``plans``; the robot is reset with ``seed`` before each."""
    import numpy as np

    results = []
    for label, objective, measure in plans:
        response = client.plan(objective, measure)
        traj = response.trajectory
        planned = [float(np.trace(np.reshape(b.covariance, (len(b.mean), len(b.mean)))))
                   for b in traj.beliefs]
        result = ExecutedPlan(
            label=label, objective=objective, measure=measure, success=bool(response.success),
            message=response.message, solver_status=response.solver_status,
            iterations=int(response.iterations), solve_time=float(response.solve_time),
            objective_value=float(response.objective_value),
            planned_sum_trace=float(response.sum_trace_covariance), planned_traces=planned,
            planned_states=[list(b.mean) for b in traj.beliefs],
            controls=np.reshape(traj.controls, (-1, max(1, traj.control_dim))).tolist()
            if traj.control_dim else [], seed=seed, filter=str(traj.filter),
            plan_id=str(getattr(traj, 'plan_id', '')))
        if response.success:
            client.reset(seed)
            executed = client.execute(traj)
            result.executed_success = bool(executed.success)
            result.executed_message = executed.message
            result.executed_filter = str(executed.filter)
            result.executed_traces = [float(v) for v in executed.executed_traces]
            result.executed_means = [list(b.mean) for b in executed.executed_beliefs]
            result.verdict_reasons = [str(v) for v in getattr(executed, 'verdict_reasons', [])]
            result.executed_steps = max(0, len(executed.executed_beliefs) - 1)
            result.replans = int(getattr(executed, 'replans', 0))
            result.replan_failures = int(getattr(executed, 'replan_failures', 0))
            result.revision = int(getattr(executed, 'revision', 0))
        results.append(result)
    return results


class DemoGraph:
    """The demo graph: the installed executables and an in-process :class:`DemoClient`.

    The three executables run on a leased ``ROS_DOMAIN_ID`` (discovery on localhost).

    Used by ``og-demo``, the cross-process tests and the benchmarks. :meth:`close` stops
    every process by PID (also on errors during start-up) and gives the domain back.
    """

    NODES = (('og_planner', 'planner_node'), ('sim_robot', 'sim_robot_node'),
             ('og_planner', 'tracker_node'))

    #: Topics whose subscriber count must include the recorder before the run starts
    #: (topic, subscribers without the recorder); ``execution_events`` too when the
    #: tracker publishes it.
    RECORDED_CHECK = (('planned_trajectory', 1), ('range', 1), ('cmd', 1),
                      ('executed_belief', 0), ('ground_truth_state', 0), ('run_info', 0),
                      ('robot_info', 2),
                      ('execute/_action/feedback', 1))

    def __init__(self, params_file: Path, log_dir: Path, extra_args: Sequence[str] = (),
                 timeout: float = 30.0, record: Optional[Path] = None) -> None:
        import rclpy

        from og_planner.ros.processes import allocate_domain_id, start_node

        self.params_file = Path(params_file)
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.lease = allocate_domain_id()
        self.domain_id = self.lease.domain_id
        self.procs: list = []
        self.context = None
        self.client: Optional[DemoClient] = None
        self.recorded: dict = {}
        self.recorder = None
        self.run_info_pub = None
        try:
            args = ['--ros-args', '--params-file', str(self.params_file), *extra_args]
            for pkg, exe in self.NODES:
                self.procs.append(start_node(pkg, exe, self.domain_id, args,
                                             self.log_dir / f'{exe}.log'))
            self.context = rclpy.context.Context()
            rclpy.init(context=self.context, domain_id=self.domain_id,
                       signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
            self.client = DemoClient(self.context, timeout)
            self.client.wait_for_graph()
            if record is not None:
                self._start_recorder(Path(record), timeout)
        except BaseException:
            self.close()
            raise

    def _start_recorder(self, bag: Path, timeout: float) -> None:
        """Start ``recorder_node`` on every project topic and wait until it subscribed."""
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from std_msgs.msg import String

        from og_planner.ros.processes import start_node, wait_until

        # The run_info publisher exists first, so the recorder discovers the topic.
        self.run_info_pub = self.client.node.create_publisher(
            String, 'run_info', QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.recorder = start_node('og_planner', 'recorder_node', self.domain_id,
                                   ['--ros-args', '-p', f'output:={bag}',
                                    '-p', 'discovery_period:=0.05'],
                                   self.log_dir / 'recorder_node.log')
        node = self.client.node
        checks = list(self.RECORDED_CHECK)
        if node.count_publishers('execution_events'):  # a tracker that publishes them
            checks.append(('execution_events', 0))  # volatile: "started" must not be lost

        def subscribed() -> bool:
            if not self.recorder.running():
                raise RuntimeError(f'recorder_node exited: {self.recorder.output()[-500:]}')
            self.client.executor.spin_once(timeout_sec=0.01)
            return all(node.count_subscribers(topic) > others for topic, others in checks)
        wait_until(subscribed, timeout, what='the recorder to subscribe to the project topics')

    def finish_recording(self, run_info: str, timeout: float = 10.0) -> int:
        """Publish ``run_info``, then stop the recorder (SIGINT: the bag is closed cleanly).

        Returns the recorder's exit code (0 when the bag was written completely).
        """
        from rclpy.duration import Duration
        from std_msgs.msg import String

        if self.recorder is None:
            return 0
        self.run_info_pub.publish(String(data=run_info))
        self.run_info_pub.wait_for_all_acked(Duration(seconds=timeout))
        # Let the last volatile messages (the final feedback, status) reach the recorder.
        self.spin_until(lambda: False, 0.3)
        code = self.recorder.stop(timeout=timeout)
        self.recorder = None
        return code

    @classmethod
    def for_problem(cls, problem, log_dir: Path, sim: Optional[dict] = None,
                    tracker: Optional[dict] = None, planner: Optional[dict] = None,
                    timeout: float = 30.0, extra_args: Sequence[str] = ()) -> 'DemoGraph':
        """Start a graph whose planner default and simulated robot are ``problem``.

        The tracker leaves resets to the caller (seeded runs).
        """
        params = write_params_file(problem, Path(log_dir) / 'params.yaml', {
            'planner': planner or {},
            'sim_robot': {'mode': 'lockstep', **(sim or {})},
            'tracker': {'reset_robot_on_execute': False, **(tracker or {})},
        })
        return cls(params, log_dir, extra_args, timeout=timeout)

    def subscribe(self, topic: str, msg_type, qos=10) -> list:
        """Collect every message of ``topic`` into the returned list (spun by the client)."""
        store = self.recorded.setdefault(topic, [])
        self.client.node.create_subscription(msg_type, topic, store.append, qos)
        return store

    def spin_until(self, predicate, timeout: float = 5.0) -> bool:
        """Spin the client until ``predicate()`` holds or ``timeout`` s pass."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.client.executor.spin_once(timeout_sec=0.02)
        return bool(predicate())

    def dead(self) -> list:
        """Names of the nodes that exited."""
        return [p.name for p in self.procs if not p.running()]

    def logs(self, tail: int = 3000) -> str:
        """Return the end of every node's output."""
        return '\n'.join(f'--- {p.name}\n{p.output()[-tail:]}' for p in self.procs)

    def close(self) -> None:
        """Stop everything (idempotent).

        Every step runs even when an earlier one raises (or a test timeout interrupts it):
        no node outlives the graph.
        """
        import contextlib

        import rclpy

        from og_planner.ros.processes import stop_all

        recorder, client, context = self.recorder, self.client, self.context
        self.recorder = self.client = self.context = None
        with contextlib.ExitStack() as stack:
            # Run in reverse order of registration: the recorder first (its bag is closed
            # while data still flows), then the client, the nodes, the context, the lease.
            stack.callback(self.lease.release)
            if context is not None:
                stack.callback(rclpy.try_shutdown, context=context)
            stack.callback(stop_all, self.procs)
            if client is not None:
                stack.callback(client.destroy)
            if recorder is not None:
                stack.callback(recorder.stop)

    def __enter__(self) -> 'DemoGraph':
        """Return the graph (it is already running)."""
        return self

    def __exit__(self, *exc) -> None:
        """Stop everything (:meth:`close`)."""
        self.close()

