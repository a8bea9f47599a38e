"""The live teleoperation graph for a real ROS 2 Jazzy install (colcon):

    ros2 launch hand_retarget_ros teleop.launch.py record:=true                      # camera -> HPE -> ...
    ros2 launch hand_retarget_ros teleop.launch.py camera_source:=realsense
    ros2 launch hand_retarget_ros teleop.launch.py bag:=/path/to/skeleton.mcap       # skeleton player
    ros2 launch hand_retarget_ros teleop.launch.py policy:=true                      # the grasp policy acts
    ros2 launch hand_retarget_ros teleop.launch.py namespace:=left                   # /left/hand_pose/skeleton ...
    ros2 launch hand_retarget_ros teleop.launch.py foxglove:=8765                    # + the Foxglove live view
    ros2 launch hand_retarget_ros teleop.launch.py camera_source:=none \\
        depth_topic:=/camera/camera/depth/image_rect_raw                             # realsense2_camera -> our HPE

sim_node + retarget_node always. The front end: with ``bag`` empty (the default), camera_node
(``camera_source``: synthetic, the embedded default -- the synthetic operator seen by a synthetic depth
camera --, file with ``input_path``, or realsense; ``none``: no camera_node) and hpe_node (``hpe:=true``, the
default; it reads ``depth_topic`` and its ``depth_info_topic``, so a camera driver of your own can feed it;
``hpe:=false`` for an HPE of your own publishing hand_pose/skeleton). With ``bag`` set, skeleton_player plays it
instead. With ``policy:=true``, policy_node (the trained grasp policy, docs/imitation.md) drives the sim instead of
retarget_node and any front end; publish a demonstration's state on sim/initial_state to start an episode.
recorder_node with ``record:=true``; foxglove_node with ``foxglove:=[HOST:]PORT`` (a Foxglove WebSocket server
there: open https://app.foxglove.dev/?ds=foxglove-websocket&ds.url=ws://HOST:PORT, docs/usage.md). When a finite source ends (camera_node's synthetic operator or file, the
skeleton player's bag) the launch shuts down.

Every topic and service name is relative, so ``namespace:=left`` moves the whole graph (``/tf``, ``/tf_static``,
``/diagnostics`` and ``/clock`` stay global, docs/contracts.md §2); node names are arguments
(``sim_node_name:=...``). Every node gets its params file's values from the package share (``config/<node>.yaml``,
as ``hand-retarget teleop`` does in a pip-only environment), passed as a dictionary: launch_ros writes it under the
wildcard key, so it reaches the node whatever its name and namespace. ``use_sim_time:=true`` puts every node on
the ``/clock`` that sim_node publishes. The package's Fast DDS profile (docs/contracts.md §6: larger shared-memory
segment for depth frames) is opt-in: ``fastdds_profile:=<path>`` (``fastdds_profile:=default`` = the package's).
"""

import os

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, RegisterEventHandler, SetEnvironmentVariable, Shutdown
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

PACKAGE = "hand_retarget_ros"
NODES = (
    "sim_node",
    "retarget_node",
    "policy_node",
    "recorder_node",
    "camera_node",
    "hpe_node",
    "skeleton_player",
    "foxglove_node",
)


def params(config, filename):
    """The ``ros__parameters`` of ``config/<node>.yaml`` as a dictionary (a file keyed by the node's name would
    miss a node in a namespace or renamed)."""
    with open(os.path.join(config, filename)) as f:
        return yaml.safe_load(f)[filename[: -len(".yaml")]]["ros__parameters"]


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), "config")
    bag = LaunchConfiguration("bag")
    record = LaunchConfiguration("record")
    method = LaunchConfiguration("method")
    eval_mode = LaunchConfiguration("eval_mode")
    output_dir = LaunchConfiguration("output_dir")
    camera_source = LaunchConfiguration("camera_source")
    policy = LaunchConfiguration("policy")
    namespace = LaunchConfiguration("namespace")
    depth_topic = LaunchConfiguration("depth_topic")
    fastdds = LaunchConfiguration("fastdds_profile")
    foxglove = LaunchConfiguration("foxglove")
    sim_time = {"use_sim_time": LaunchConfiguration("use_sim_time")}
    teleop = PythonExpression(["'", policy, "'.lower() != 'true'"])
    front_end = ["'", bag, "' == '' and '", policy, "'.lower() != 'true'"]
    camera = IfCondition(PythonExpression(front_end + [" and '", camera_source, "' != 'none'"]))
    hpe = IfCondition(PythonExpression(front_end + [" and '", LaunchConfiguration("hpe"), "'.lower() == 'true'"]))
    player = IfCondition(PythonExpression(["'", bag, "' != '' and '", policy, "'.lower() != 'true'"]))
    profile = PythonExpression(
        ["r'", os.path.join(config, "fastdds_profile.xml"), "' if '", fastdds, "' == 'default' else '", fastdds, "'"]
    )

    camera_node = Node(
        package=PACKAGE,
        executable="camera_node",
        name=LaunchConfiguration("camera_node_name"),
        namespace=namespace,
        output="screen",
        parameters=[
            params(config, "camera_node.yaml"),
            sim_time,
            {
                "source": camera_source,
                "input_path": LaunchConfiguration("input_path"),
                "seed": LaunchConfiguration("seed"),
            },
        ],
        condition=camera,
    )
    skeleton_player = Node(
        package=PACKAGE,
        executable="skeleton_player",
        name=LaunchConfiguration("skeleton_player_name"),
        namespace=namespace,
        output="screen",
        parameters=[params(config, "skeleton_player.yaml"), sim_time, {"bag": bag}],
        condition=player,
    )
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "bag",
                default_value="",
                description="skeleton bag for skeleton_player (empty: no player, e.g. a live HPE)",
            ),
            DeclareLaunchArgument(
                "camera_source",
                default_value="synthetic",
                description="camera_node source without a bag: synthetic | file | realsense | none "
                "(none: no camera_node; hpe_node still runs on depth_topic)",
            ),
            DeclareLaunchArgument(
                "input_path",
                default_value="",
                description="camera_source file: a folder of 16-bit PNGs or a bag of depth images",
            ),
            DeclareLaunchArgument("seed", default_value="0", description="camera_source synthetic: operator seed"),
            DeclareLaunchArgument(
                "hpe",
                default_value="true",
                description="run hpe_node (depth_topic -> hand_pose/skeleton) without a bag; false: "
                "your own HPE publishes hand_pose/skeleton",
            ),
            DeclareLaunchArgument(
                "depth_topic",
                default_value="camera/depth/image_raw",
                description="hpe_node's depth image input (relative: in the namespace), e.g. "
                "/camera/camera/depth/image_rect_raw of realsense2_camera",
            ),
            DeclareLaunchArgument(
                "depth_info_topic",
                default_value=PythonExpression(
                    [
                        "'",
                        depth_topic,
                        "'.rsplit('/', 1)[0] + '/camera_info' if '/' in '",
                        depth_topic,
                        "' else 'camera_info'",
                    ]
                ),
                description="hpe_node's camera_info input (default: camera_info beside depth_topic)",
            ),
            DeclareLaunchArgument("record", default_value="false", description="run recorder_node"),
            DeclareLaunchArgument(
                "policy",
                default_value="false",
                description="true: policy_node (the grasp policy) instead of retarget_node + front end",
            ),
            DeclareLaunchArgument(
                "checkpoint",
                default_value="",
                description="policy:=true: policy checkpoint ('' = the shipped models/grasp_policy.pt)",
            ),
            DeclareLaunchArgument(
                "foxglove",
                default_value="",
                description="[HOST:]PORT: run foxglove_node, a Foxglove WebSocket server there (e.g. 8765; '' = none)",
            ),
            DeclareLaunchArgument("method", default_value="hybrid", description="ik | pso | hybrid"),
            DeclareLaunchArgument("eval_mode", default_value="kinematic", description="kinematic | physics"),
            DeclareLaunchArgument("output_dir", default_value="bags", description="recorder_node bag directory"),
            DeclareLaunchArgument(
                "namespace",
                default_value="",
                description="ROS namespace of every node (e.g. left); /tf, /tf_static, /diagnostics "
                "and /clock stay global",
            ),
            DeclareLaunchArgument(
                "use_sim_time",
                default_value="false",
                description="every node on sim_node's /clock (the simulated time)",
            ),
            *[DeclareLaunchArgument(f"{n}_name", default_value=n, description=f"node name of {n}") for n in NODES],
            DeclareLaunchArgument(
                "fastdds_profile",
                default_value="",
                description="FASTRTPS_DEFAULT_PROFILES_FILE for the nodes: '' = leave the environment's "
                "DDS set-up alone, default = the package's config/fastdds_profile.xml",
            ),
            SetEnvironmentVariable(
                "FASTRTPS_DEFAULT_PROFILES_FILE",
                profile,
                condition=IfCondition(PythonExpression(["'", fastdds, "' != ''"])),
            ),
            Node(
                package=PACKAGE,
                executable="sim_node",
                name=LaunchConfiguration("sim_node_name"),
                namespace=namespace,
                output="screen",
                parameters=[params(config, "sim_node.yaml"), sim_time],
            ),
            Node(
                package=PACKAGE,
                executable="retarget_node",
                name=LaunchConfiguration("retarget_node_name"),
                namespace=namespace,
                output="screen",
                parameters=[params(config, "retarget_node.yaml"), sim_time, {"method": method, "eval_mode": eval_mode}],
                condition=IfCondition(teleop),
            ),
            Node(
                package=PACKAGE,
                executable="policy_node",
                name=LaunchConfiguration("policy_node_name"),
                namespace=namespace,
                output="screen",
                parameters=[
                    params(config, "policy_node.yaml"),
                    sim_time,
                    {"checkpoint": LaunchConfiguration("checkpoint")},
                ],
                condition=IfCondition(policy),
            ),
            Node(
                package=PACKAGE,
                executable="recorder_node",
                name=LaunchConfiguration("recorder_node_name"),
                namespace=namespace,
                output="screen",
                parameters=[
                    params(config, "recorder_node.yaml"),
                    sim_time,
                    {
                        "output_dir": output_dir,
                        # a list of lists: an array of strings (a flat list of substitutions is one string)
                        "parameter_nodes": [
                            [LaunchConfiguration("retarget_node_name")],
                            [LaunchConfiguration("sim_node_name")],
                        ],
                    },
                ],
                condition=IfCondition(record),
            ),
            camera_node,
            Node(
                package=PACKAGE,
                executable="hpe_node",
                name=LaunchConfiguration("hpe_node_name"),
                namespace=namespace,
                output="screen",
                parameters=[params(config, "hpe_node.yaml"), sim_time],
                remappings=[
                    ("camera/depth/image_raw", depth_topic),
                    ("camera/depth/camera_info", LaunchConfiguration("depth_info_topic")),
                ],
                condition=hpe,
            ),
            skeleton_player,
            Node(
                package=PACKAGE,
                executable="foxglove_node",
                name=LaunchConfiguration("foxglove_node_name"),
                namespace=namespace,
                output="screen",
                parameters=[params(config, "foxglove_node.yaml"), sim_time, {"address": foxglove}],
                condition=IfCondition(PythonExpression(["'", foxglove, "' != ''"])),
            ),
            # a finite source (the synthetic operator, a file, a bag) ends the run
            RegisterEventHandler(
                OnProcessExit(
                    target_action=camera_node, on_exit=[Shutdown(reason="camera_node ended (end of its source)")]
                )
            ),
            RegisterEventHandler(
                OnProcessExit(
                    target_action=skeleton_player, on_exit=[Shutdown(reason="skeleton_player ended (end of the bag)")]
                )
            ),
        ]
    )
