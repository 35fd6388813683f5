<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ctr_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the ctr graph: per-node parameter files, the launcher (parameters, processes, supervision, evaluation), the in-process graph and the graph benchmark.</description>
  <maintainer email="ctr@example.org">ctr developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ctr_controller</exec_depend>
  <exec_depend>ctr_estimator</exec_depend>
  <exec_depend>ctr_graph</exec_depend>
  <exec_depend>ctr_interfaces</exec_depend>
  <exec_depend>ctr_sim</exec_depend>
  <exec_depend>foxglove-sdk</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-websockets</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
