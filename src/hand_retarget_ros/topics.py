"""Every topic and service name of the live graph, once (docs/contracts.md §2).

Names are relative, as the nodes create them, so that a namespace (``--ros-args -r __ns:=/left``) moves the whole
graph; :func:`bag` gives the absolute name a bag stores (the recorder writes names without the namespace). The
four global names (``/diagnostics``, ``/tf``, ``/tf_static``, ``/clock``) are absolute by ROS convention.
"""

from __future__ import annotations

# --- front end: camera and hand pose estimator
DEPTH_IMAGE = "camera/depth/image_raw"  # sensor_msgs/Image, 16UC1 mm
DEPTH_INFO = "camera/depth/camera_info"  # sensor_msgs/CameraInfo
SKELETON = "hand_pose/skeleton"  # geometry_msgs/PoseArray, 21 joints (empty: no hand)
SKELETON_GT = "hand_pose/skeleton_gt"  # geometry_msgs/PoseArray, the synthetic camera's ground truth
SKELETON_MARKERS = "hand_pose/markers"  # visualization_msgs/MarkerArray

# --- retargeting
ACTIONS = "hand_model/actions"  # sensor_msgs/JointState, the 29 actuator targets
TARGET_MARKERS = "retarget/target_markers"  # visualization_msgs/MarkerArray, the rescaled skeleton

# --- simulator
JOINT_STATES = "hand_model/joint_states"  # sensor_msgs/JointState
KEYPOINTS = "hand_model/keypoints"  # geometry_msgs/PoseArray, the model's 21 keypoints
CONTACT_DISTANCES = "hand_model/contact_distances"  # std_msgs/Float64MultiArray, palm + 5 fingertips
OBJECT_POSE = "object/pose"  # geometry_msgs/PoseStamped
OBJECT_INITIAL_POSE = "object/initial_pose"  # geometry_msgs/PoseStamped, latched: the object's start
SIM_STATE = "sim/state"  # std_msgs/Float64MultiArray, the full MuJoCo state + ctrl
SIM_INITIAL_STATE = "sim/initial_state"  # std_msgs/Float64MultiArray, latched: a start state
SIM_EPISODE = "sim/episode"  # std_msgs/Int32, latched: the episode counter
SIM_MARKERS = "sim/markers"  # visualization_msgs/MarkerArray, the scene's collision geoms
SIM_TRANSFORMS = "sim/transforms"  # geometry_msgs/TransformStamped (and /tf where tf2_msgs exists)
SIM_TRANSFORMS_STATIC = "sim/transforms_static"  # geometry_msgs/TransformStamped, latched
SIM_IMAGE = "camera/sim/image_raw"  # sensor_msgs/Image rgb8 (render_rate_hz > 0)

# --- global by ROS convention
DIAGNOSTICS = "/diagnostics"
TF = "/tf"
TF_STATIC = "/tf_static"
CLOCK = "/clock"

# --- in bags only
EPISODE_METADATA = "/episode/metadata"  # std_msgs/String, JSON

# --- services (std_srvs/Trigger)
SIM_RESET = "sim/reset"
RECORDER_START = "recorder/start"
RECORDER_STOP = "recorder/stop"
PRIVATE_START = "~/start"  # policy_node
PRIVATE_STOP = "~/stop"


def bag(name: str) -> str:
    """The absolute name a bag stores for a graph topic (``hand_pose/skeleton`` -> ``/hand_pose/skeleton``)."""
    return name if name.startswith("/") else "/" + name
