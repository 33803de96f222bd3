<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>chisel_bringup</name>
  <version>0.1.0</version>
  <description>What starts the chisel graph: the component container, the graph runner, two hosts over network namespaces, bench, floor and soak, and the installed config.</description>
  <maintainer email="maintainers@chisel-force-display.org">Chisel force display maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>chisel_common</exec_depend>
  <exec_depend>chisel_bag</exec_depend>
  <exec_depend>chisel_analysis</exec_depend>
  <exec_depend>chisel_force_sensor</exec_depend>
  <exec_depend>chisel_virtual_model</exec_depend>
  <exec_depend>chisel_admittance</exec_depend>
  <exec_depend>chisel_drive_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-tornado</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>builtin_interfaces</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
