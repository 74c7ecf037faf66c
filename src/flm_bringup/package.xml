<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flm_bringup</name>
  <version>0.1.0</version>
  <description>The bringup of the cable-stiffened flexible link rig and its twin: launch files, the one plan of nodes behind them and `flm bringup`, the SROS2 access-control policy, and `flm move`.</description>
  <maintainer email="flm@example.org">flm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>flm_common</exec_depend>
  <!-- the nodes it starts -->
  <exec_depend>flm_driver</exec_depend>
  <exec_depend>flm_sensors</exec_depend>
  <exec_depend>flm_sim</exec_depend>
  <exec_depend>flm_analysis</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
