"""The demo graph for cross-process tests: the three installed executables on a leased
domain, and an in-process client (og_planner.demo.DemoClient) that also records topics."""
from __future__ import annotations

import threading
from pathlib import Path
from typing import Dict, List, Optional, Sequence

from og_planner.demo import DemoClient, write_params_file
from og_planner.processes import allocate_domain_id, start_node, stop_all


class Graph:
    """Start planner_node, sim_robot_node and tracker_node; :meth:`close` stops them."""

    def __init__(self, problem, log_dir: Path, sim: Optional[dict] = None,
                 tracker: Optional[dict] = None, planner: Optional[dict] = None,
                 timeout: float = 20.0) -> None:
        import rclpy

        self.lease = allocate_domain_id()
        self.procs = []
        self.context = None
        self.client = None
        try:
            params = write_params_file(problem, Path(log_dir) / 'params.yaml', {
                'planner': planner or {},
                'sim_robot': {'mode': 'lockstep', **(sim or {})},
                'tracker': {'reset_robot_on_execute': False, **(tracker or {})},
            })
            args = ['--ros-args', '--params-file', str(params)]
            domain = self.lease.domain_id
            for pkg, exe in (('og_planner', 'planner_node'), ('sim_robot', 'sim_robot_node'),
                             ('og_planner', 'tracker_node')):
                self.procs.append(start_node(pkg, exe, domain, args, Path(log_dir) / f'{exe}.log'))
            self.context = rclpy.context.Context()
            rclpy.init(context=self.context, domain_id=domain,
                       signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
            self.client = DemoClient(self.context, timeout)
            self.client.wait_for_graph()
        except BaseException:
            self.close()
            raise
        self._lock = threading.Lock()
        self.recorded: Dict[str, List] = {}

    def subscribe(self, topic: str, msg_type, qos=10) -> List:
        """Collect every message of ``topic`` into the returned list (spun by the client)."""
        store = self.recorded.setdefault(topic, [])
        self.client.node.create_subscription(msg_type, topic, store.append, qos)
        return store

    def logs(self) -> str:
        return '\n'.join(f'--- {p.name}\n{p.output()[-3000:]}' for p in self.procs)

    def close(self) -> None:
        import rclpy

        if self.client is not None:
            self.client.destroy()
            self.client = None
        stop_all(self.procs)
        if self.context is not None:
            rclpy.try_shutdown(context=self.context)
            self.context = None
        self.lease.release()
