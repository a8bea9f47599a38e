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

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
