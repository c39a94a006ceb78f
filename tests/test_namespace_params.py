"""Parameter files apply their node sections in any namespace (issue 9).

``ros2 launch og_planner demo.launch.py namespace:=demo`` (or ``-r __ns:=/demo``) puts the
nodes at ``/demo/planner`` etc.; a YAML section keyed ``planner:`` matches only ``/planner``
and was silently ignored there. The project's files key node sections ``/**/<node>``. Here
the installed executables are started the way ``ros2 run``/``ros2 launch`` start them
(``--ros-args --params-file``), with and without a namespace, and the test's own node reads
the parameters back through each node's ``get_parameters`` service.
"""
from pathlib import Path

import pytest
import yaml

pytest.importorskip('og_interfaces_msgs.srv')

import rclpy
from rcl_interfaces.srv import GetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import parameter_value_to_python

from og_planner.core.models.scenarios import load_scenario
from og_planner.demo.graph import write_params_file
from og_planner.ros.processes import start_node

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = [ROOT / 'og_planner' / 'config' / 'paper_range_squared.yaml',
           ROOT / 'og_planner' / 'config' / 'tracker.yaml',
           ROOT / 'sim_robot' / 'config' / 'sim_robot.yaml']

#: Node-section values that differ from every node's default.
SECTIONS = {
    'planner': {'max_iterations': 37, 'default_objective': 'og'},
    'sim_robot': {'rate_hz': 7.5, 'seed': 5},
    'tracker': {'measurement_timeout': 3.25},
}
EXECUTABLES = {'planner': ('og_planner', 'planner_node'),
               'sim_robot': ('sim_robot', 'sim_robot_node'),
               'tracker': ('og_planner', 'tracker_node')}


def _get_parameters(node, executor, fqn: str, names, timeout: float = 30.0) -> dict:
    client = node.create_client(GetParameters, f'{fqn}/get_parameters')
    try:
        assert client.wait_for_service(timeout_sec=timeout), f'no {fqn}/get_parameters'
        future = client.call_async(GetParameters.Request(names=list(names)))
        executor.spin_until_future_complete(future, timeout_sec=timeout)
        assert future.done(), f'{fqn}/get_parameters did not answer in {timeout} s'
        values = future.result().values
        return {n: parameter_value_to_python(v) for n, v in zip(names, values)}
    finally:
        node.destroy_client(client)


@pytest.mark.parametrize('path', CONFIGS, ids=lambda p: p.name)
def test_config_node_sections_match_any_namespace(path):
    keys = list(yaml.safe_load(path.read_text()))
    assert keys, path
    for key in keys:
        assert key == '/**' or key.startswith('/**/'), (
            f'{path.name}: section {key!r} matches only the node in the root namespace; '
            f'key it /**/{key.lstrip("/")}')


def test_written_params_file_keys_node_sections_for_any_namespace(tmp_path):
    path = write_params_file(load_scenario('paper_range_squared'), tmp_path / 'p.yaml',
                             SECTIONS)
    data = yaml.safe_load(path.read_text())
    assert list(data) == ['/**', '/**/planner', '/**/sim_robot', '/**/tracker']


def test_node_sections_apply_with_and_without_namespace(ros_context, ros_domain_id,
                                                        node_processes, tmp_path):
    params = write_params_file(load_scenario('paper_range_squared'), tmp_path / 'p.yaml',
                               SECTIONS)
    started = []  # (fully qualified name, section)
    for node, (package, executable) in EXECUTABLES.items():
        started.append((f'/demo/{node}', node))
        node_processes.append(start_node(
            package, executable, ros_domain_id,
            ['--ros-args', '--params-file', str(params), '-r', '__ns:=/demo'],
            log_path=tmp_path / f'{node}_ns.log', name=f'{node} in /demo'))
    started.append(('/planner', 'planner'))
    node_processes.append(start_node(
        'og_planner', 'planner_node', ros_domain_id, ['--ros-args', '--params-file', str(params)],
        log_path=tmp_path / 'planner_root.log', name='planner in /'))

    node = rclpy.create_node('namespace_params_test', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        for fqn, section in started:
            expected = SECTIONS[section]
            try:
                got = _get_parameters(node, executor, fqn, list(expected))
            except AssertionError:
                logs = '\n'.join(f'--- {p.name}\n{p.output()[-1500:]}' for p in node_processes)
                raise AssertionError(f'{fqn} did not answer; logs:\n{logs}') from None
            assert got == expected, f'{fqn}: node section not applied'
    finally:
        executor.shutdown()
        node.destroy_node()
