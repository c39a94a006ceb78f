"""The launch file, read with stand-in ``launch`` / ``launch_ros`` modules (issue 17).

``launch`` and ``launch_ros`` are not installable here, so the test imports
``og_planner/launch/demo.launch.py`` with small stand-in modules in ``sys.modules`` that
record every action's arguments. From the record it checks that

* every launch argument is declared and used (and nothing undeclared is used);
* the planner, the tracker and sim_robot are required: each has ``on_exit`` = a
  ``Shutdown`` (the graph ends when one of them exits); the optional recorder is not;
* ``sim_mode:=timed`` takes effect: sim_robot_node is started (a real process) with exactly
  the command line those arguments mean for rcl (launch_ros passes the ``parameters`` in
  order as ``--params-file``, a ``ParameterFile(allow_substs=True)`` with its ``$(var
  ...)`` substituted, ``namespace`` as ``-r __ns:=``) and its ``mode`` parameter, read
  through its ``get_parameters`` service, is ``timed`` — the real rcl precedence (before,
  the ``/**`` override of a parameter dict lost against the YAML's ``/**/sim_robot: mode``).
"""
from __future__ import annotations

import importlib.util
import re
import sys
import types
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

import rclpy
from rcl_interfaces.srv import GetParameters
from rclpy.executors import SingleThreadedExecutor

from og_planner.ros.processes import (
    ExecutableNotFoundError,
    find_executable,
    start_node,
    wait_until,
)

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / 'og_planner' / 'launch' / 'demo.launch.py'
SHARE = ROOT / 'og_planner'  # the source tree holds what setup.py installs under share/
TIMEOUT = 60.0
REQUIRED = {'planner_node', 'tracker_node', 'sim_robot_node'}


class Recorded:
    """A stand-in action or substitution: its class name, positional and keyword arguments."""

    created: list = []

    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs
        Recorded.created.append(self)

    def __repr__(self) -> str:
        return f'{type(self).__name__}{self.args}{self.kwargs}'


def _stand_ins() -> dict:
    """Return the stand-in modules: one ``Recorded`` subclass per name the launch file imports."""
    layout = {
        'launch': ['LaunchDescription'],
        'launch.actions': ['DeclareLaunchArgument', 'Shutdown'],
        'launch.conditions': ['IfCondition'],
        'launch.substitutions': ['LaunchConfiguration', 'PathJoinSubstitution'],
        'launch_ros': [],
        'launch_ros.actions': ['Node'],
        'launch_ros.parameter_descriptions': ['ParameterFile', 'ParameterValue'],
        'launch_ros.substitutions': ['FindPackageShare'],
    }
    modules = {}
    for name, classes in layout.items():
        module = types.ModuleType(name)
        for cls in classes:
            setattr(module, cls, type(cls, (Recorded,), {}))
        modules[name] = module
    return modules


@pytest.fixture
def description(monkeypatch):
    """Return the launch description built with the stand-ins (``Recorded`` objects)."""
    for name, module in _stand_ins().items():
        monkeypatch.setitem(sys.modules, name, module)
    Recorded.created = []
    spec = importlib.util.spec_from_file_location('demo_launch_stand_in', LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description()


def _walk(value):
    """Every ``Recorded`` object reachable from ``value`` (arguments, lists, dicts)."""
    if isinstance(value, Recorded):
        yield value
        for item in (*value.args, *value.kwargs.values()):
            yield from _walk(item)
    elif isinstance(value, (list, tuple)):
        for item in value:
            yield from _walk(item)
    elif isinstance(value, dict):
        for item in value.values():
            yield from _walk(item)


def _kind(obj) -> str:
    return type(obj).__name__


def evaluate(value, config: dict, tmp_path: Path):
    """Return what launch makes of a (stand-in) substitution or parameter entry: a string/path."""
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):
        return ''.join(evaluate(v, config, tmp_path) for v in value)
    kind = _kind(value)
    if kind == 'LaunchConfiguration':
        return config[value.args[0]]
    if kind == 'FindPackageShare':
        assert value.args == ('og_planner',)
        return str(SHARE)
    if kind == 'PathJoinSubstitution':
        return str(Path(*[evaluate(v, config, tmp_path) for v in value.args[0]]))
    if kind == 'ParameterFile':
        path = evaluate(value.args[0], config, tmp_path)
        if not value.kwargs.get('allow_substs'):
            return path
        text = re.sub(r'\$\(var (\w+)\)', lambda m: config[m.group(1)], Path(path).read_text())
        out = tmp_path / f'substituted_{Path(path).name}'
        out.write_text(text)
        return str(out)
    raise AssertionError(f'no evaluation for {value!r}')


def _declared(description) -> dict:
    return {a.args[0]: a.kwargs.get('default_value') for a in description.args[0]
            if _kind(a) == 'DeclareLaunchArgument'}


def _nodes(description) -> dict:
    return {n.kwargs['executable']: n for n in description.args[0] if _kind(n) == 'Node'}


def test_every_launch_argument_is_declared_and_used(description):
    declared = _declared(description)
    used = set()
    for action in description.args[0]:
        if _kind(action) == 'DeclareLaunchArgument':
            continue
        for obj in _walk(action):
            if _kind(obj) == 'LaunchConfiguration':
                used.add(obj.args[0])
            elif _kind(obj) == 'ParameterFile' and obj.kwargs.get('allow_substs'):
                path = evaluate(obj.args[0], {}, Path('/nonexistent'))
                used |= set(re.findall(r'\$\(var (\w+)\)', Path(path).read_text()))
    assert set(declared) == {'params_file', 'sim_mode', 'namespace', 'record', 'output'}
    assert used == set(declared), (f'declared, not used: {set(declared) - used}; used, '
                                   f'not declared: {used - set(declared)}')


def test_required_nodes_shut_the_graph_down(description):
    nodes = _nodes(description)
    assert set(nodes) == REQUIRED | {'recorder_node'}
    for executable, node in nodes.items():
        on_exit = node.kwargs.get('on_exit')
        if executable in REQUIRED:
            assert on_exit is not None and _kind(on_exit) == 'Shutdown', executable
            assert executable.replace('_node', '') in on_exit.kwargs['reason']
        else:
            assert on_exit is None and 'condition' in node.kwargs


def _command_line(node, config: dict, tmp_path: Path) -> list:
    """Return the ROS arguments launch_ros gives ``node``: name, namespace, parameter files."""
    arguments = ['--ros-args']
    if 'name' in node.kwargs:
        arguments += ['-r', f'__node:={evaluate(node.kwargs["name"], config, tmp_path)}']
    namespace = evaluate(node.kwargs.get('namespace', ''), config, tmp_path)
    for entry in node.kwargs.get('parameters', []):
        assert not isinstance(entry, dict), 'a dict becomes a /** key: it loses (issue 17)'
        arguments += ['--params-file', evaluate(entry, config, tmp_path)]
    if namespace:
        arguments += ['-r', f'__ns:=/{namespace.strip("/")}']
    return arguments


def _parameter(context, node_name: str, name: str, proc):
    probe = rclpy.create_node('launch_test_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    try:
        client = probe.create_client(GetParameters, f'{node_name}/get_parameters')
        assert client.wait_for_service(timeout_sec=TIMEOUT), proc.output()[-3000:]

        def answered():
            assert proc.running(), proc.output()[-3000:]
            future = client.call_async(GetParameters.Request(names=[name]))
            executor.spin_until_future_complete(future, timeout_sec=5.0)
            return future.result() if future.done() else None
        return wait_until(answered, TIMEOUT, what=f'{node_name} parameters').values[0]
    finally:
        executor.remove_node(probe)
        probe.destroy_node()


@pytest.mark.parametrize('sim_mode, namespace', [('timed', ''), ('timed', 'demo'),
                                                 ('lockstep', '')])
def test_sim_mode_takes_effect(sim_mode, namespace, description, ros_context, node_processes,
                               tmp_path):
    try:
        find_executable('sim_robot', 'sim_robot_node')
    except ExecutableNotFoundError:
        pytest.skip('sim_robot_node not installed (run scripts/setup.sh)')
    defaults = _declared(description)
    config = {name: evaluate(default, {}, tmp_path) for name, default in defaults.items()}
    config.update(sim_mode=sim_mode, namespace=namespace)
    # The shipped parameter file sets the other mode: the launch argument must win.
    yaml_mode = re.search(r'/\*\*/sim_robot:\n  ros__parameters:\n(?:    .*\n)*?    mode: (\w+)',
                          Path(config['params_file']).read_text())
    assert yaml_mode and yaml_mode.group(1) == 'lockstep'
    arguments = _command_line(_nodes(description)['sim_robot_node'], config, tmp_path)
    proc = start_node('sim_robot', 'sim_robot_node', ros_context.get_domain_id(), arguments,
                      log_path=tmp_path / 'sim_robot.log')
    node_processes.append(proc)
    name = f'/{namespace}/sim_robot' if namespace else '/sim_robot'
    value = _parameter(ros_context, name, 'mode', proc)
    assert value.string_value == sim_mode, (arguments, proc.output()[-3000:])


def test_a_star_override_loses_against_the_node_key(ros_context, node_processes, tmp_path):
    """A ``/**`` override after the parameter file loses against its ``/**/sim_robot`` key.

    Why the launch file uses a node-specific key: a ``/**`` key is what launch_ros makes of
    a parameter dict (the old ``{'mode': sim_mode}``).
    """
    try:
        find_executable('sim_robot', 'sim_robot_node')
    except ExecutableNotFoundError:
        pytest.skip('sim_robot_node not installed (run scripts/setup.sh)')
    star = tmp_path / 'star.yaml'
    star.write_text('/**:\n  ros__parameters:\n    mode: timed\n')
    params = SHARE / 'config' / 'paper_range_squared.yaml'
    proc = start_node('sim_robot', 'sim_robot_node', ros_context.get_domain_id(),
                      ['--ros-args', '--params-file', str(params), '--params-file', str(star)],
                      log_path=tmp_path / 'sim_robot.log')
    node_processes.append(proc)
    assert _parameter(ros_context, '/sim_robot', 'mode', proc).string_value == 'lockstep'
