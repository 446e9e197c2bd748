<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>acld_ros</name>
  <version>0.1.0</version>
  <description>The ROS 2 layer every ACLD testbed node shares (the shell over acld_core): the executor and spinning, signal QoS and stamps, /diagnostics, parameter descriptors and checks.</description>
  <maintainer email="maintainers@acld-testbed.org">ACLD testbed maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>acld_core</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
