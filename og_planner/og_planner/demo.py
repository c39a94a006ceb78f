"""The run command ``og-demo``: plan, execute and compare on a scenario, across processes.

It starts the three installed executables — ``planner_node`` and ``tracker_node``
(og_planner) and ``sim_robot_node`` (sim_robot), exactly what ``ros2 run`` starts — on a
leased ``ROS_DOMAIN_ID`` with discovery on localhost, then, as a ROS client:

1. asks the planner for the initial path's evaluation (objective ``initial``), the OG plan
   (condition number, as in the paper) and the T-LQG plan of the scenario;
2. executes each plan through the tracker's ``execute`` action (the robot is reset with a
   seed before each execution, so runs are reproducible);
3. prints, per step, the planned tr P⁺_t next to the executed EKF tr P_t, and the sums.

Ctrl-C (SIGINT) or SIGTERM stops every process it started, cleanly, by PID.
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
    and ``node_sections`` (``{node_name: {param: value}}``) — what ``--params-file`` reads.
    """
    import yaml

    from og_planner.conversions import problem_to_parameters

    doc = {'/**': {'ros__parameters': problem_to_parameters(problem)}}
    for node, values in (node_sections or {}).items():
        doc[node] = {'ros__parameters': dict(values)}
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
    """The ROS side of the demo: plan-service client, reset client and action client."""

    def __init__(self, context, timeout: float) -> None:
        import rclpy
        from rclpy.action import ActionClient

        from og_interfaces_msgs.action import Execute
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

    def wait_for_graph(self) -> None:
        """Wait (bounded) until the plan and reset services and the execute action are up."""
        end = time.monotonic() + self.timeout
        for name, ready in (('plan service', self.plan_client.wait_for_service),
                            ('reset_robot service', self.reset_client.wait_for_service),
                            ('execute action', self.execute_client.wait_for_server)):
            if not ready(timeout_sec=max(0.1, end - time.monotonic())):
                raise TimeoutError(f'{name} not available after {self.timeout:.0f} s')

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
            raise RuntimeError('the tracker rejected the execute goal')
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

    def __init__(self, params_file: Path, log_dir: Path, extra_args: Sequence[str] = (),
                 timeout: float = 30.0) -> None:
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
        except BaseException:
            self.close()
            raise

    @classmethod
    def for_problem(cls, problem, log_dir: Path, sim: Optional[dict] = None,
                    tracker: Optional[dict] = None, planner: Optional[dict] = None,
                    timeout: float = 30.0) -> 'DemoGraph':
        """A graph whose planner default and simulated robot are ``problem``; the tracker
        leaves resets to the caller (seeded runs)."""
        params = write_params_file(problem, Path(log_dir) / 'params.yaml', {
            'planner': planner or {},
            'sim_robot': {'mode': 'lockstep', **(sim or {})},
            'tracker': {'reset_robot_on_execute': False, **(tracker or {})},
        })
        return cls(params, log_dir, timeout=timeout)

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
        """Stop everything (idempotent)."""
        import rclpy

        from og_planner.processes import stop_all

        if self.client is not None:
            self.client.destroy()
            self.client = None
        stop_all(self.procs)
        if self.context is not None:
            rclpy.try_shutdown(context=self.context)
            self.context = None
        self.lease.release()

    def __enter__(self) -> 'DemoGraph':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``og-demo``."""
    parser = argparse.ArgumentParser(prog='og-demo', description=__doc__.split('\n')[0])
    parser.add_argument('--params-file', type=Path, default=None,
                        help='ROS parameter YAML for all nodes (default: the installed '
                             'config/paper_range_squared.yaml)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the robot before each run')
    parser.add_argument('--timeout', type=float, default=30.0,
                        help='bound on every wait [s] (default 30)')
    parser.add_argument('--log-dir', type=Path, default=None,
                        help='where the nodes\' output goes (default: a temporary folder)')
    parser.add_argument('--json', action='store_true', help='print the results as JSON')
    args = parser.parse_args(argv)

    params = args.params_file or default_params_file()
    if params is None or not Path(params).is_file():
        print(f'og-demo: parameter file not found: {params} (build and source the workspace)',
              file=sys.stderr)
        return 2
    log_dir = args.log_dir or Path(os.environ.get('ROS_LOG_DIR', '/tmp')) / 'og_demo'
    log_dir.mkdir(parents=True, exist_ok=True)

    # SIGTERM behaves like Ctrl-C: unwind, stop the nodes, exit.
    def _terminate(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, _terminate)

    graph = None
    try:
        graph = DemoGraph(params, log_dir, ['-p', 'tracker:reset_robot_on_execute:=false'],
                          timeout=args.timeout)
        results = run_plans(graph.client, seed=args.seed)
        if args.json:
            print(json.dumps([asdict(r) | {'executed_sum_trace': r.executed_sum_trace}
                              for r in results], indent=2))
        else:
            print(f'og-demo: params {params}, ROS_DOMAIN_ID {graph.domain_id}, seed {args.seed}')
            print(format_table(results))
        if graph.dead():
            print(f'og-demo: node(s) exited early: {graph.dead()}; logs in {log_dir}',
                  file=sys.stderr)
            return 1
        ok = all(r.success and r.executed_success for r in results)
        return 0 if ok else 1
    except KeyboardInterrupt:
        print('og-demo: interrupted; stopping the nodes', file=sys.stderr)
        return 130
    except (TimeoutError, RuntimeError) as err:
        print(f'og-demo: {err}; node logs in {log_dir}', file=sys.stderr)
        return 1
    finally:
        if graph is not None:
            graph.close()

if __name__ == '__main__':
    sys.exit(main())
