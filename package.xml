<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hand_retarget_ros</name>
  <version>0.1.0</version>
  <description>
    Task-oriented hand motion retargeting (IK + Hybrid PSO) for teleoperating a simulated
    dexterous hand in MuJoCo: depth camera, hand pose estimation, retargeting, simulation,
    rosbag2 recording/replay and a GAIL policy node.
  </description>
  <maintainer email="maintainer@example.com">hand_retarget_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages imported by src/ and launch/ (test/test_packaging.py checks the list against the imports) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <!-- TF publishing is used where tf2_msgs is importable -->
  <exec_depend>tf2_msgs</exec_depend>

  <!-- Python dependencies (requirements.txt), by their keys in ros/rosdistro rosdep/python.yaml -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-stable-baselines3-pip</exec_depend>
  <!-- No rosdep key exists (rosdistro's python.yaml) for: mujoco, torch (python3-pytorch-pip is an end-of-life
       alias scheduled for removal), rosbags, mcap, mcap-ros2-support, gymnasium, minari, sb3-contrib.
       Install those with `pip install -r requirements.txt` (README "Using from ROS 2"); rosdep skips nothing
       on their account because they are not declared here. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-catkin-pkg</test_depend>
  <test_depend>python3-websockets</test_depend>
  <!-- No rosdep key for: yourdfpy, gymnasium-robotics, ruff (requirements-test.txt), foxglove-sdk (requirements.txt) -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
