<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>acld_ros2cli</name>
  <version>0.1.0</version>
  <description>The ros2 command where ros2cli and rosbag2 are not installed (the PyPI ROS 2 wheels): run, pkg, node, topic, service, param, interface, bag, security.</description>
  <maintainer email="maintainers@acld-testbed.org">ACLD testbed maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>acld_ros</exec_depend>
  <exec_depend>acld_bag</exec_depend>
  <exec_depend>acld_identification</exec_depend>
  <exec_depend>acld_bringup</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
