<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flm_driver</name>
  <version>0.1.0</version>
  <description>Drives the DYNAMIXEL PRO H54 hub of the cable-stiffened flexible link rig over RS485 with the 3-4-5 trajectory and input shapers; the hub interface both hub nodes share (its services, parameters and move validation).</description>
  <maintainer email="flm@example.org">flm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>flm_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>dynamixel_sdk</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <!-- the safety state's property-based test (test/test_hub_safety.py) -->
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
