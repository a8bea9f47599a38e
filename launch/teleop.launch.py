"""The live teleoperation graph for a real ROS 2 Jazzy install (colcon):

    ros2 launch hand_retarget_ros teleop.launch.py record:=true                      # camera -> HPE -> ...
    ros2 launch hand_retarget_ros teleop.launch.py camera_source:=realsense
    ros2 launch hand_retarget_ros teleop.launch.py bag:=/path/to/skeleton.mcap       # skeleton player
    ros2 launch hand_retarget_ros teleop.launch.py policy:=true                      # the grasp policy acts

sim_node + retarget_node always. The front end: with ``bag`` empty (the default), camera_node
(``camera_source``: synthetic, the embedded default -- the synthetic operator seen by a synthetic depth
camera --, file with ``input_path``, or realsense) feeding hpe_node; ``camera_source:=none`` runs neither,
for an HPE of your own publishing /hand_pose/skeleton. With ``bag`` set, skeleton_player plays it instead.
With ``policy:=true``, policy_node (the trained grasp policy, docs/imitation.md) drives the sim instead of
retarget_node and any front end; publish a demonstration's state on /sim/initial_state to start an episode.
recorder_node with ``record:=true``. Every node loads its params file from the package share
(``config/<node>.yaml``), as ``hand-retarget teleop`` does in a pip-only environment, and the Fast DDS
profile of the package is used unless ``fastdds_profile:=''`` (docs/contracts.md §6: larger shared-memory
segment for depth frames).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

PACKAGE = 'hand_retarget_ros'


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    bag = LaunchConfiguration('bag')
    record = LaunchConfiguration('record')
    method = LaunchConfiguration('method')
    eval_mode = LaunchConfiguration('eval_mode')
    output_dir = LaunchConfiguration('output_dir')
    camera_source = LaunchConfiguration('camera_source')
    policy = LaunchConfiguration('policy')
    teleop = PythonExpression(["'", policy, "'.lower() != 'true'"])
    camera = IfCondition(
        PythonExpression(["'", bag, "' == '' and '", camera_source, "' != 'none' and '", policy, "'.lower() != 'true'"])
    )
    return LaunchDescription([
        DeclareLaunchArgument('bag', default_value='',
                              description='skeleton bag for skeleton_player (empty: no player, e.g. a live HPE)'),
        DeclareLaunchArgument('camera_source', default_value='synthetic',
                              description='camera_node source without a bag: synthetic | file | realsense | none '
                                          '(none: no camera_node / hpe_node)'),
        DeclareLaunchArgument('input_path', default_value='',
                              description='camera_source file: a folder of 16-bit PNGs or a bag of depth images'),
        DeclareLaunchArgument('seed', default_value='0', description='camera_source synthetic: operator seed'),
        DeclareLaunchArgument('record', default_value='false', description='run recorder_node'),
        DeclareLaunchArgument('policy', default_value='false',
                              description='true: policy_node (the grasp policy) instead of retarget_node + front end'),
        DeclareLaunchArgument('checkpoint', default_value='',
                              description="policy:=true: policy checkpoint ('' = the shipped models/grasp_policy.pt)"),
        DeclareLaunchArgument('method', default_value='hybrid', description='ik | pso | hybrid'),
        DeclareLaunchArgument('eval_mode', default_value='kinematic', description='kinematic | physics'),
        DeclareLaunchArgument('output_dir', default_value='bags', description='recorder_node bag directory'),
        DeclareLaunchArgument('fastdds_profile', default_value=os.path.join(config, 'fastdds_profile.xml'),
                              description='FASTRTPS_DEFAULT_PROFILES_FILE for the nodes'),
        SetEnvironmentVariable('FASTRTPS_DEFAULT_PROFILES_FILE', LaunchConfiguration('fastdds_profile')),
        Node(
            package=PACKAGE, executable='sim_node', name='sim_node', output='screen',
            parameters=[os.path.join(config, 'sim_node.yaml')],
        ),
        Node(
            package=PACKAGE, executable='retarget_node', name='retarget_node', output='screen',
            parameters=[os.path.join(config, 'retarget_node.yaml'), {'method': method, 'eval_mode': eval_mode}],
            condition=IfCondition(teleop),
        ),
        Node(
            package=PACKAGE, executable='policy_node', name='policy_node', output='screen',
            parameters=[os.path.join(config, 'policy_node.yaml'), {'checkpoint': LaunchConfiguration('checkpoint')}],
            condition=IfCondition(policy),
        ),
        Node(
            package=PACKAGE, executable='recorder_node', name='recorder_node', output='screen',
            parameters=[os.path.join(config, 'recorder_node.yaml'), {'output_dir': output_dir}],
            condition=IfCondition(record),
        ),
        Node(
            package=PACKAGE, executable='camera_node', name='camera_node', output='screen',
            parameters=[os.path.join(config, 'camera_node.yaml'),
                        {'source': camera_source, 'input_path': LaunchConfiguration('input_path'),
                         'seed': LaunchConfiguration('seed')}],
            condition=camera,
        ),
        Node(
            package=PACKAGE, executable='hpe_node', name='hpe_node', output='screen',
            parameters=[os.path.join(config, 'hpe_node.yaml')],
            condition=camera,
        ),
        Node(
            package=PACKAGE, executable='skeleton_player', name='skeleton_player', output='screen',
            parameters=[os.path.join(config, 'skeleton_player.yaml'), {'bag': bag}],
            condition=IfCondition(PythonExpression(["'", bag, "' != '' and '", policy, "'.lower() != 'true'"])),
        ),
    ])
