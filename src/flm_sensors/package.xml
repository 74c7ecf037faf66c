<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flm_sensors</name>
  <version>0.1.0</version>
  <description>Publishes the two opto-NCDT 1402 laser channels and the servo trigger from the DAQ at 1 kHz.</description>
  <maintainer email="flm@example.org">flm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>flm_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
