<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ctr_graph</name>
  <version>0.1.0</version>
  <description>The ROS 2 runtime the three nodes share: topic names, frames and QoS, the 1 kHz message codecs, the node runtime (parameters, priority, bad-input guard) and the per-tick row logs.</description>
  <maintainer email="ctr@example.org">ctr developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>ctr_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
