<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>chisel_virtual_model</name>
  <version>0.1.0</version>
  <description>Virtual model of the chiseling operation: low-pass filter, blow detector, supported object, Eq 14 switching, proper and modified models, and the virtual_model node.</description>
  <maintainer email="maintainers@chisel-force-display.org">Chisel force display maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- build: setup.py builds the node's kernel ahead of time (chisel_common.aot) -->
  <depend>chisel_common</depend>
  <build_depend>python3-numba</build_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>rclpy</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
