"""The parameter layer (og_planner.ros.parameters) and the one start-up policy (node_runner).

In-process: a node declared with the layer carries the descriptor ranges
(``describe_parameters``), converts integers for doubles and an empty array of any type,
refuses a bad change naming the field with a bounded reason and leaves the value unchanged,
and refuses bad start-up values with :class:`ParameterError`. The real nodes' descriptors
have their ranges. Cross-process: every node's executable exits 1 with the reason for a bad
start-up parameter (before, the recorder exited 2 and the tracker kept running with the
default).
"""
from __future__ import annotations

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('og_interfaces_msgs.msg')

from rclpy.node import Node
from rclpy.parameter import Parameter

from og_planner.core.models.errors import ProblemError
from og_planner.ros.parameters import ParameterError, ParameterSpec, declare_parameters
from og_planner.ros.processes import (ExecutableNotFoundError, find_executable, start_node,
                                      wait_until)


def _positive(value):
    return None if value > 0 else f'gain = {value!r}: must be > 0'


SPECS = (
    ParameterSpec('gain', 'double', 1.0, 'A gain.', '> 0', range=(0.0, 10.0),
                  validate=_positive),
    ParameterSpec('count', 'integer', 3, 'A count.', range=(1, 5)),
    ParameterSpec('weights', 'double_array', [], 'Weights.'),
    ParameterSpec('name', 'string', 'x', 'A name.', read_only=True),
)


def _check(values):
    if len(values['weights']) > values['count']:
        raise ProblemError.for_field('weights', values['weights'] * 100,
                                     f'at most count = {values["count"]} values')


@pytest.fixture
def node(ros_context):
    made = Node('layer_test', context=ros_context)
    params = declare_parameters(made, SPECS, check=_check)
    made.params = params
    try:
        yield made
    finally:
        made.destroy_node()


def test_descriptors_carry_ranges_and_types(node):
    gain, count, weights, name = node.describe_parameters(['gain', 'count', 'weights', 'name'])
    assert [(r.from_value, r.to_value) for r in gain.floating_point_range] == [(0.0, 10.0)]
    assert [(r.from_value, r.to_value, r.step) for r in count.integer_range] == [(1, 5, 1)]
    assert not gain.integer_range and not weights.floating_point_range
    assert weights.type == Parameter.Type.DOUBLE_ARRAY.value  # not BYTE_ARRAY from []
    assert name.read_only and gain.additional_constraints == '> 0'
    assert gain.description == 'A gain.'


def test_integers_for_doubles_and_empty_arrays_are_converted(node):
    assert node.set_parameters([Parameter('gain', value=2)])[0].successful
    assert node.get_parameter('gain').type_ == Parameter.Type.DOUBLE
    assert node.params.get('gain') == 2.0 and isinstance(node.params.get('gain'), float)
    assert node.set_parameters([Parameter('weights', value=[1, 2])])[0].successful
    assert node.params.get('weights') == [1.0, 2.0]
    assert node.set_parameters([Parameter('weights', Parameter.Type.STRING_ARRAY, [])]
                               )[0].successful
    assert node.get_parameter('weights').type_ == Parameter.Type.DOUBLE_ARRAY
    assert node.params.values() == {'gain': 2.0, 'count': 3, 'weights': [], 'name': 'x'}


def test_refusals_name_the_field_and_change_nothing(node):
    result = node.set_parameters([Parameter('gain', value=0.0)])[0]
    assert not result.successful and result.reason == 'gain = 0.0: must be > 0'
    result = node.set_parameters([Parameter('weights', value=[1.0] * 4)])[0]
    assert not result.successful and result.reason.startswith('weights = [1.0, 1.0, 1.0, ')
    assert result.reason.endswith('at most count = 3 values') and len(result.reason) < 400
    # rclpy's own range check (the descriptor), before the callbacks.
    result = node.set_parameters([Parameter('gain', value=11.0)])[0]
    assert not result.successful and 'gain' in result.reason
    assert node.params.values() == {'gain': 1.0, 'count': 3, 'weights': [], 'name': 'x'}
    # A change of several parameters together is checked together.
    assert node.set_parameters_atomically([Parameter('count', value=4),
                                           Parameter('weights', value=[1.0] * 4)]).successful


@pytest.mark.parametrize('override, fragment', [
    (Parameter('gain', value=-1.0), 'gain'),
    (Parameter('gain', value='fast'), 'invalid parameter gain'),
    (Parameter('weights', value=[1.0] * 9), 'at most count = 3 values'),
])
def test_bad_startup_values_raise(ros_context, override, fragment):
    made = Node('layer_startup', context=ros_context, parameter_overrides=[override])
    try:
        with pytest.raises(ParameterError, match=fragment):
            declare_parameters(made, SPECS, check=_check)
    finally:
        made.destroy_node()


def test_the_nodes_descriptors_have_their_ranges(ros_context):
    from og_planner.planner.node import PlannerNode
    from sim_robot.settings import WORKSPACE_BOUND_RANGE
    from sim_robot.sim_robot_node import SimRobotNode
    planner = PlannerNode(context=ros_context)
    robot = SimRobotNode(context=ros_context)
    try:
        horizon, noise = planner.describe_parameters(['horizon', 'measurement_noise'])
        assert [(r.from_value, r.to_value) for r in horizon.integer_range] == [(1, 10000)]
        assert [(r.from_value, r.to_value) for r in noise.floating_point_range] == [
            (1e-30, 1e6)]
        bound, seed, noise = robot.describe_parameters(
            ['workspace_bound', 'seed', 'measurement_noise'])
        assert [(r.from_value, r.to_value) for r in bound.floating_point_range] == [
            WORKSPACE_BOUND_RANGE]
        assert [r.from_value for r in seed.integer_range] == [0]
        assert [(r.from_value, r.to_value) for r in noise.floating_point_range] == [
            (1e-30, 1e6)]
    finally:
        planner.destroy_node()
        robot.destroy_node()


@pytest.mark.parametrize('package, executable, override, fragment', [
    ('og_planner', 'planner_node', 'time_limit:=-1.0', 'time_limit'),
    ('og_planner', 'tracker_node', 'measurement_timeout:=-1.0',
     'measurement_timeout = -1.0: must be in [0.01, 3600]'),
    ('sim_robot', 'sim_robot_node', 'mode:=fast', 'mode'),
    ('og_planner', 'recorder_node', 'storage:=zip', 'refusing to record: storage'),
])
def test_a_bad_startup_parameter_exits_1(ros_domain_id, node_processes, tmp_path, package,
                                         executable, override, fragment):
    try:
        find_executable(package, executable)
    except ExecutableNotFoundError as err:
        pytest.skip(str(err))
    proc = start_node(package, executable, ros_domain_id,
                      ['--ros-args', '-p', override, '-p', f'output:={tmp_path / "bag"}'],
                      log_path=tmp_path / f'{executable}.log')
    node_processes.append(proc)
    code = proc.popen.wait(timeout=30)
    assert code == 1, proc.output()
    assert fragment in proc.output(), proc.output()
    assert 'Traceback' not in proc.output(), proc.output()


MODE = ParameterSpec('mode', 'string', 'every', 'A mode.')


def test_a_boolean_for_a_string_is_refused(ros_context):
    """No coercion of the booleans YAML 1.1 makes of words (``-p mode:=off`` sends False).

    A string parameter takes strings only, at start-up and on a change; a node that accepts
    a boolean for one of its words does so itself (the tracker's ``replan_mode``).
    """
    made = Node('words_test', context=ros_context)
    try:
        params = declare_parameters(made, [MODE])
        for value in (False, True, 3):
            assert not made.set_parameters([Parameter('mode', value=value)])[0].successful
            assert params.get('mode') == 'every'
    finally:
        made.destroy_node()
    made = Node('words_test2', context=ros_context,
                parameter_overrides=[Parameter('mode', Parameter.Type.BOOL, False)])
    try:
        with pytest.raises(ParameterError, match='invalid parameter mode'):
            declare_parameters(made, [MODE])
    finally:
        made.destroy_node()


@pytest.mark.parametrize('spelling, deprecated', [('off', True), ('none', False)])
def test_tracker_replan_mode_at_start_up(ros_domain_id, node_processes, tmp_path, spelling,
                                         deprecated):
    """``-p replan_mode:=off`` (YAML: False) starts the tracker, warning: deprecated.

    ``none`` starts it without the warning.
    """
    try:
        find_executable('og_planner', 'tracker_node')
    except ExecutableNotFoundError as err:
        pytest.skip(str(err))
    proc = start_node('og_planner', 'tracker_node', ros_domain_id,
                      ['--ros-args', '-p', f'replan_mode:={spelling}'],
                      log_path=tmp_path / 'tracker_node.log')
    node_processes.append(proc)
    wait_until(lambda: 'tracker ready' in proc.output() or proc.popen.poll() is not None,
               30.0, what='the tracker ready')
    out = proc.output()
    assert proc.popen.poll() is None and 'tracker ready' in out, out
    assert ('replan_mode false (YAML 1.1 reads off as a boolean) is deprecated: taken as '
            "'none'" in out) == deprecated, out
    assert ('deprecated' in out) == deprecated, out
