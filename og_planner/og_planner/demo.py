"""The run command ``og-demo``: plan, execute, record and report, across processes.

It starts the three installed executables — ``planner_node`` and ``tracker_node``
(og_planner) and ``sim_robot_node`` (sim_robot), exactly what ``ros2 run`` starts — and
``recorder_node`` on a leased ``ROS_DOMAIN_ID`` with discovery on localhost, then, as a
ROS client:

1. asks the planner for the initial path's evaluation (objective ``initial``), the OG plan
   (condition number, as in the paper) and the T-LQG plan of the scenario;
2. executes each plan through the tracker's ``execute`` action (the robot is reset with a
   seed before each execution, so runs are reproducible);
3. prints, per step, the planned tr P⁺_t next to the executed EKF tr P_t, and the sums;
4. publishes the run's settings on ``run_info``, closes the bag, and writes the report
   from the bag alone (:func:`og_planner.report.record_from_bag`: the Monte Carlo is
   re-run from the recorded plans and seeds) into ``runs/<timestamp>/<scenario>/``:
   ``bag/``, ``summary.json``, ``report.md`` and the figures.

``--scenario all`` does this for every paper scenario and writes a top-level
``report.md`` with the verdicts on the paper's claims. Ctrl-C (SIGINT) or SIGTERM stops
every process it started, cleanly, by PID; the bag of what happened so far stays readable.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import List, Optional, Sequence

#: Plans the demo asks for: (label, objective, measure).
DEFAULT_PLANS = (('initial', 'initial', ''), ('og', 'og', 'condition_number'),
                 ('tlqg', 'tlqg', ''))


@dataclass
class ExecutedPlan:
    """One plan and its execution, as plain data (JSON-able)."""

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

    @property
    def executed_sum_trace(self) -> float:
        """Σ_{t=1}^{K} tr P_t of the executed EKF (t = 0 is the shared prior)."""
        return float(sum(self.executed_traces[1:]))


def default_params_file() -> Optional[Path]:
    """The installed ``share/og_planner/config/paper_range_squared.yaml``, if any."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = Path(prefix) / 'share' / 'og_planner' / 'config' / 'paper_range_squared.yaml'
        if prefix and candidate.is_file():
            return candidate
    return None


def write_params_file(problem, path: Path, node_sections: Optional[dict] = None) -> Path:
    """Write a ROS parameter YAML for ``problem``: the problem under ``/**`` (every node)
    and ``node_sections`` (``{node_name: {param: value}}``) under ``/**/<node_name>`` (the
    node in any namespace; later sections win) — what ``--params-file`` reads.
    """
    import yaml

    from og_planner.conversions import problem_to_parameters

    doc = {'/**': {'ros__parameters': problem_to_parameters(problem)}}
    for node, values in (node_sections or {}).items():
        doc[f'/**/{node}'] = {'ros__parameters': dict(values)}
    path = Path(path)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def format_table(results: Sequence[ExecutedPlan]) -> str:
    """Per-step planned vs executed traces of every plan, then the sums."""
    lines = []
    for r in results:
        head = (f'== {r.label}: objective={r.objective}'
                f'{"/" + r.measure if r.measure else ""}  status={r.solver_status}  '
                f'iterations={r.iterations}  solve={1e3 * r.solve_time:.1f} ms')
        lines.append(head)
        if not r.success:
            lines.append(f'   plan failed: {r.message}')
            continue
        lines.append(f'   {"t":>3}  {"planned tr P+":>14}  {"executed tr P":>14}  {"ratio":>7}')
        for t, planned in enumerate(r.planned_traces):
            executed = r.executed_traces[t] if t < len(r.executed_traces) else float('nan')
            ratio = executed / planned if planned > 0 else float('nan')
            lines.append(f'   {t:>3}  {planned:>14.6f}  {executed:>14.6f}  {ratio:>7.3f}')
        lines.append(f'   {"sum":>3}  {r.planned_sum_trace:>14.6f}  {r.executed_sum_trace:>14.6f}'
                     '   (t = 1..K)')
        if not r.executed_success:
            lines.append(f'   execution failed: {r.executed_message}')
    lines.append('')
    lines.append(f'{"plan":>8}  {"planned Σ tr P+":>16}  {"executed Σ tr P":>16}  '
                 f'{"exec/plan":>9}  {"status":>16}')
    for r in results:
        ratio = (r.executed_sum_trace / r.planned_sum_trace
                 if r.success and r.planned_sum_trace > 0 else float('nan'))
        lines.append(f'{r.label:>8}  {r.planned_sum_trace:>16.6f}  {r.executed_sum_trace:>16.6f}'
                     f'  {ratio:>9.3f}  {r.solver_status:>16}')
    return '\n'.join(lines)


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
        """Wait (bounded by ``timeout`` in all) for the plan and reset services, the execute
        action server and a ``robot_info`` with ``ready`` true; ``TimeoutError`` naming what
        was missing otherwise."""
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
        """Spin until the tracker's /diagnostics report the robot ready with ``robot info
        revision`` >= ``revision`` (bounded)."""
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
            if traj.control_dim else [], seed=seed)
        if response.success:
            client.reset(seed)
            executed = client.execute(traj)
            result.executed_success = bool(executed.success)
            result.executed_message = executed.message
            result.executed_traces = [float(v) for v in executed.executed_traces]
            result.executed_means = [list(b.mean) for b in executed.executed_beliefs]
        results.append(result)
    return results


class DemoGraph:
    """The demo graph: the three installed executables on a leased ``ROS_DOMAIN_ID``
    (discovery on localhost) and an in-process :class:`DemoClient`.

    Used by ``og-demo``, the cross-process tests and the benchmarks. :meth:`close` stops
    every process by PID (also on errors during start-up) and gives the domain back.
    """

    NODES = (('og_planner', 'planner_node'), ('sim_robot', 'sim_robot_node'),
             ('og_planner', 'tracker_node'))

    #: Topics whose subscriber count must include the recorder before the run starts
    #: (topic, subscribers without the recorder).
    RECORDED_CHECK = (('planned_trajectory', 1), ('range', 1), ('cmd', 1),
                      ('executed_belief', 0), ('ground_truth_state', 0), ('run_info', 0),
                      ('robot_info', 2),
                      ('execute/_action/feedback', 1))

    def __init__(self, params_file: Path, log_dir: Path, extra_args: Sequence[str] = (),
                 timeout: float = 30.0, record: Optional[Path] = None) -> None:
        import rclpy

        from og_planner.processes import allocate_domain_id, start_node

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

        from og_planner.processes import start_node, wait_until

        # The run_info publisher exists first, so the recorder discovers the topic.
        self.run_info_pub = self.client.node.create_publisher(
            String, 'run_info', QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.recorder = start_node('og_planner', 'recorder_node', self.domain_id,
                                   ['--ros-args', '-p', f'output:={bag}',
                                    '-p', 'discovery_period:=0.05'],
                                   self.log_dir / 'recorder_node.log')
        node = self.client.node

        def subscribed() -> bool:
            if not self.recorder.running():
                raise RuntimeError(f'recorder_node exited: {self.recorder.output()[-500:]}')
            self.client.executor.spin_once(timeout_sec=0.01)
            return all(node.count_subscribers(topic) > others
                       for topic, others in self.RECORDED_CHECK)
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
        """A graph whose planner default and simulated robot are ``problem``; the tracker
        leaves resets to the caller (seeded runs)."""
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
        """The end of every node's output."""
        return '\n'.join(f'--- {p.name}\n{p.output()[-tail:]}' for p in self.procs)

    def close(self) -> None:
        """Stop everything (idempotent). Every step runs even when an earlier one raises
        (or a test timeout interrupts it): no node outlives the graph."""
        import contextlib

        import rclpy

        from og_planner.processes import stop_all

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
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run_info_text(scenario: str, results: Sequence[ExecutedPlan], seed: int, runs: int,
                  mc_seed: int, params: Path) -> str:
    """The ``run_info`` JSON of a demo run (:func:`og_planner.report.make_run_info`)."""
    from og_planner.report import make_run_info

    plans = [{'label': r.label, 'objective': r.objective, 'measure': r.measure,
              'status': r.solver_status, 'iterations': r.iterations,
              'solve_time': r.solve_time, 'objective_value': r.objective_value,
              'message': r.message, 'executed': bool(r.success), 'execution_seed': seed,
              'execution_message': r.executed_message} for r in results]
    return make_run_info(scenario, plans, execution_seed=seed, monte_carlo_runs=runs,
                         monte_carlo_seed=mc_seed, params_file=str(params))


def scenario_params(scenario: str, out_dir: Path) -> Path:
    """The parameter file of a scenario: the installed one for the default scenario, else
    one written from :func:`og_planner.core.scenarios.load_scenario` into ``out_dir``."""
    from og_planner.core.scenarios import load_scenario

    installed = default_params_file()
    if scenario == 'paper_range_squared' and installed is not None:
        return installed
    return write_params_file(load_scenario(scenario), out_dir / 'params.yaml')


def run_scenario(scenario: str, out_dir: Path, params: Path, seed: int, runs: int,
                 mc_seed: int, timeout: float, progress: bool, quiet: bool = False):
    """Plan, execute and record one scenario through the graph, then report from the bag.

    Returns ``(results, summary)``: the executed plans and the report's summary dict.
    """
    from og_planner.report import record_from_bag, write_report

    out_dir.mkdir(parents=True, exist_ok=True)
    bag = out_dir / 'bag'
    with DemoGraph(params, out_dir / 'logs', ['-p', 'tracker:reset_robot_on_execute:=false'],
                   timeout=timeout, record=bag) as graph:
        results = run_plans(graph.client, seed=seed)
        if not quiet:
            print(f'og-demo: {scenario}: params {params}, ROS_DOMAIN_ID {graph.domain_id}, '
                  f'seed {seed}')
            print(format_table(results))
        dead = graph.dead()
        if dead:
            raise RuntimeError(f'node(s) exited early: {dead}; logs in {out_dir / "logs"}')
        code = graph.finish_recording(run_info_text(scenario, results, seed, runs, mc_seed,
                                                    params))
        if code != 0:
            raise RuntimeError(f'recorder_node exited with {code}; see {out_dir / "logs"}')
    record = record_from_bag(bag, runs=runs, progress=progress)
    paths = write_report(record, out_dir)
    summary = json.loads(paths['summary'].read_text(encoding='utf-8'))
    return results, summary


def format_verdicts(summary: dict) -> str:
    """One line per claim of the paper: confirmed or not, with the numbers."""
    lines = []
    for claim in summary.get('claims', []):
        lines.append(f'  [{claim["verdict"]}] {claim["statement"]}: {claim["detail"]}')
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``og-demo``."""
    from og_planner.core.scenarios import SCENARIOS
    from og_planner.report import int_at_least

    parser = argparse.ArgumentParser(prog='og-demo', description=__doc__.split('\n')[0])
    parser.add_argument('--scenario', default='paper_range_squared',
                        choices=[*SCENARIOS, 'all'],
                        help='paper scenario, or "all" (default: paper_range_squared, the '
                             'paper\'s first: the README\'s main job)')
    parser.add_argument('--params-file', type=Path, default=None,
                        help='ROS parameter YAML for all nodes instead of the scenario\'s')
    parser.add_argument('--seed', type=int_at_least(0), default=0,
                        help='reset seed of the robot before each execution (default 0)')
    parser.add_argument('--runs', type=int_at_least(1), default=200,
                        help='Monte-Carlo runs per plan in the report (default 200)')
    parser.add_argument('--mc-seed', type=int_at_least(0), default=0,
                        help='Monte-Carlo seed: run i is reset with mc_seed + i (default 0)')
    parser.add_argument('--out', type=Path, default=Path('runs'),
                        help='parent of the runs/<timestamp>/ folder (default: runs)')
    parser.add_argument('--timeout', type=float, default=30.0,
                        help='bound on every wait [s] (default 30)')
    parser.add_argument('--progress', action=argparse.BooleanOptionalAction, default=None,
                        help='Monte-Carlo progress bar (default: when stderr is a terminal)')
    args = parser.parse_args(argv)
    if args.params_file is not None and not args.params_file.is_file():
        parser.error(f'--params-file: no such file: {args.params_file}')
    if args.params_file is not None and args.scenario == 'all':
        parser.error('--params-file cannot be combined with --scenario all')
    progress = sys.stderr.isatty() if args.progress is None else args.progress

    from og_planner.bag import BagError
    from og_planner.core.errors import ProblemError
    from og_planner.processes import ExecutableNotFound
    from og_planner.report import ReportError, timestamp_dir, write_overview

    # SIGINT (also when inherited as ignored) and SIGTERM: unwind, stop the nodes (the
    # recorder first, so that its bag is closed), exit.
    def _terminate(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGINT, _terminate)
    signal.signal(signal.SIGTERM, _terminate)

    root = timestamp_dir(args.out)
    scenarios = list(SCENARIOS) if args.scenario == 'all' else [args.scenario]
    overview = []
    ok = True
    try:
        for scenario in scenarios:
            out_dir = root / scenario
            out_dir.mkdir(parents=True, exist_ok=True)
            params = args.params_file or scenario_params(scenario, out_dir)
            results, summary = run_scenario(scenario, out_dir, params, args.seed, args.runs,
                                            args.mc_seed, args.timeout, progress)
            ok = ok and all(r.success and r.executed_success for r in results)
            overview.append((scenario, summary))
            print(f'\nMonte Carlo ({args.runs} runs per plan, seed {args.mc_seed}) and the '
                  f'paper\'s claims for {scenario}:')
            for row in summary.get('table', []):
                print(f'  {row["title"]:>24}: planned Σ tr P+ {row["sum_planned_trace"]:.4g}, '
                      f'MC Σ tr MSE {row["mc_sum_mse_trace"]:.4g}, '
                      f'MC/planned {row["ratio"]:.3g}')
            print(format_verdicts(summary))
            print(f'report: {out_dir / "report.md"}')
        if len(scenarios) > 1:
            intro = (f'Through the ROS graph (og-demo): for each scenario the planner node\'s '
                     f'initial-path evaluation, OG plan (condition number) and T-LQG plan, one '
                     f'execution per plan through the tracker and the simulated robot (reset '
                     f'seed {args.seed}), recorded as a rosbag2 bag, and {args.runs} '
                     f'Monte-Carlo closed-loop runs per plan (seed {args.mc_seed}) re-computed '
                     f'from the bag with the tracker\'s EKF and LQG feedback.')
            top = write_overview(root, overview, args.runs, args.mc_seed, args.seed, intro)
            print(f'\nall scenarios: {top}')
        return 0 if ok else 1
    except KeyboardInterrupt:
        bags = sorted(str(b) for b in root.glob('*/bag') if b.is_dir())
        print('og-demo: interrupted; nodes stopped; ' + (
            f'what was recorded is in {", ".join(bags)}' if bags else
            'nothing was recorded (the recorder had not started)'), file=sys.stderr)
        return 130
    except (TimeoutError, RuntimeError, ExecutableNotFound, BagError, ReportError,
            ProblemError, OSError) as err:
        print(f'og-demo: {err}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
