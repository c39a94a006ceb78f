"""Launch the og_planner demo graph: planner_node, tracker_node and sim_robot_node.

Every node reads the same parameter file (``params_file``, default the installed
``config/paper_range_squared.yaml``: the shared problem under ``/**`` plus per-node
sections). ``sim_mode`` selects the robot's protocol (``lockstep``, the default and
deterministic one, or ``timed``); it overrides the parameter file's ``sim_robot`` ``mode``
through ``config/sim_mode.yaml`` (a node-specific key given after ``params_file``: a
``{'mode': ...}`` dict would become a ``/**`` key, which loses against the file's
``/**/sim_robot`` key in rcl). Names are relative, so ``namespace`` moves the whole graph
(the parameter files key node sections ``/**/<node>``, which match in any namespace).
``record:=true`` also starts ``recorder_node``, writing a rosbag2 bag (MCAP) of the project's
topics to ``output`` (a new directory; empty: ``rosbag2_<date>`` in the current directory).

The planner, the tracker and the robot are required: when one of them exits (a refused
parameter, a crash, the lifecycle ``shutdown`` of the planner or the tracker), the whole
launch shuts down (``on_exit=Shutdown``) instead of leaving the others running.

Usage::

    ros2 launch og_planner demo.launch.py
    ros2 launch og_planner demo.launch.py params_file:=/path/to/other.yaml sim_mode:=timed
    ros2 launch og_planner demo.launch.py namespace:=demo record:=true output:=my_run
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, Shutdown
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterFile, ParameterValue
from launch_ros.substitutions import FindPackageShare


def required(node_name: str) -> Shutdown:
    """Return the action that ends the launch when the required node ``node_name`` exits."""
    return Shutdown(reason=f'{node_name} exited (a required node of the demo graph)')


def generate_launch_description() -> LaunchDescription:
    """Return the launch description of the demo graph."""
    params_file = LaunchConfiguration('params_file')
    namespace = LaunchConfiguration('namespace')
    record = LaunchConfiguration('record')
    output = LaunchConfiguration('output')
    config = PathJoinSubstitution([FindPackageShare('og_planner'), 'config'])
    # $(var sim_mode) in the file: the launch argument, as the node-specific key.
    sim_mode_file = ParameterFile(PathJoinSubstitution([config, 'sim_mode.yaml']),
                                  allow_substs=True)
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution([config, 'paper_range_squared.yaml']),
            description='Parameter YAML for all three nodes'),
        DeclareLaunchArgument(
            'sim_mode', default_value='lockstep',
            description='Simulated robot protocol: lockstep (deterministic) or timed '
                        '(overrides the parameter file\'s sim_robot mode)'),
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='Namespace of the whole graph (every name is relative)'),
        DeclareLaunchArgument(
            'record', default_value='false',
            description='true: also start recorder_node (a rosbag2 MCAP bag of the topics)'),
        DeclareLaunchArgument(
            'output', default_value='',
            description='Bag directory of the recorder (must not exist; empty: '
                        'rosbag2_<date> in the current directory)'),
        Node(package='og_planner', executable='planner_node', name='planner',
             namespace=namespace, parameters=[params_file], output='screen',
             on_exit=required('planner')),
        # tracker_node and sim_robot_node keep their own node names (their YAML sections).
        Node(package='og_planner', executable='tracker_node',
             namespace=namespace, parameters=[params_file], output='screen',
             on_exit=required('tracker')),
        Node(package='sim_robot', executable='sim_robot_node',
             namespace=namespace, parameters=[params_file, sim_mode_file],
             output='screen', on_exit=required('sim_robot')),
        # Optional (record:=true): the project's recorder, no rosbag2 needed.
        Node(package='og_planner', executable='recorder_node', namespace=namespace,
             parameters=[{'output': ParameterValue(output, value_type=str)}],
             output='screen', condition=IfCondition(record)),
    ])
