<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>chisel_analysis</name>
  <version>0.1.0</version>
  <description>The in-process simulator and the analysis of runs: run data, phases and error figures, loop timing, evaluation of operator families, loop design, frequency sweeps and plots. ROS-free.</description>
  <maintainer email="maintainers@chisel-force-display.org">Chisel force display maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>chisel_common</exec_depend>
  <exec_depend>chisel_bag</exec_depend>
  <exec_depend>chisel_force_sensor</exec_depend>
  <exec_depend>chisel_virtual_model</exec_depend>
  <exec_depend>chisel_admittance</exec_depend>
  <exec_depend>chisel_drive_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-control-pip</exec_depend>
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-scipy</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>python3-mcap-pip</test_depend>
  <test_depend>rclpy</test_depend>
  <test_depend>geometry_msgs</test_depend>
  <test_depend>sensor_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
