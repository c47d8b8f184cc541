"""ROS 2 launch file of the bench suite (the same as `gear-bench up` for ROS 2 installations).

    ros2 launch gear_bench bench.launch.py scenario:=hidden_runout speed_up:=0 record:=true bag:=run1

Arguments: scenario (name in share/gear_bench/config/scenarios: the plant, and the
program of drive and brake), setpoints (program: drive and brake run the scenario's
program; external: they follow only drive/setpoint_rpm, brake/setpoint_nm,
brake/setpoint_a from any node, e.g. your controller or `ros2 topic pub`), namespace,
speed_up ('' = real time; X = /clock lockstep at X, 0 = as fast as possible),
record (true/false), bag (bag directory), with_truth (record <ns>/truth/**).
The launch file does not end the run; stop it with Ctrl-C (launch sends SIGINT).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

# the suite, its start order and gear_pair's start gates: one source with `gear-bench up`
from gear_bench.launcher import PROGRAM_NODES, SUITE, start_gates

PACKAGE = 'gear_bench'


def _nodes(context):
    share = get_package_share_directory(PACKAGE)
    params_file = os.path.join(share, 'config', 'bench.yaml')
    name = LaunchConfiguration('scenario').perform(context)
    scenario = os.path.join(share, 'config', 'scenarios', name if name.endswith('.yaml') else name + '.yaml')
    if not os.path.isfile(scenario):
        raise RuntimeError('scenario %r not found: no %s' % (name, scenario))
    namespace = LaunchConfiguration('namespace').perform(context)
    speed_up = LaunchConfiguration('speed_up').perform(context)
    lockstep = speed_up != ''
    setpoints = LaunchConfiguration('setpoints').perform(context)
    if setpoints not in ('program', 'external'):
        raise RuntimeError("setpoints %r: 'program' (the scenario's) or 'external' (topics only)" % setpoints)
    actions = []
    record = LaunchConfiguration('record').perform(context).lower() == 'true'
    with_truth = record and LaunchConfiguration('with_truth').perform(context).lower() == 'true'
    if record:
        actions.append(Node(
            package=PACKAGE, executable='recorder', name='recorder', namespace=namespace, output='screen',
            parameters=[params_file, {
                'bag_path': LaunchConfiguration('bag').perform(context),
                'record_truth': with_truth, 'use_sim_time': lockstep}],
            sigterm_timeout='20'))
    for node in SUITE:
        overrides = {'use_sim_time': lockstep}
        if node in PROGRAM_NODES and (node == 'gear_pair' or setpoints == 'program'):
            overrides['scenario'] = scenario
        if node == 'gear_pair':
            overrides['start_subscribers'] = start_gates(SUITE, recorder=record, with_truth=with_truth)
            if lockstep:
                overrides['speed_up'] = 0.0 if speed_up == 'max' else float(speed_up)
        actions.append(Node(package=PACKAGE, executable=node, name=node, namespace=namespace,
                            output='screen', parameters=[params_file, overrides]))
    return actions


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='paper',
                              description='scenario name in share/gear_bench/config/scenarios'),
        DeclareLaunchArgument('setpoints', default_value='program',
                              description="program = drive and brake run the scenario's program; external = "
                                          'they follow only their setpoint topics, from any node'),
        DeclareLaunchArgument('namespace', default_value='/bench', description='bench namespace'),
        DeclareLaunchArgument('speed_up', default_value='',
                              description="'' = real time; X = /clock lockstep at X (0 or max = as fast as possible)"),
        DeclareLaunchArgument('record', default_value='false', description='run the recorder'),
        DeclareLaunchArgument('bag', default_value='gear_bench_bag', description='bag directory (new)'),
        DeclareLaunchArgument('with_truth', default_value='false',
                              description='record <ns>/truth/** too (marked as truth)'),
        OpaqueFunction(function=_nodes),
    ])
