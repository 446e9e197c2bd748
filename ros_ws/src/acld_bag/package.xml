<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>acld_bag</name>
  <version>0.1.0</version>
  <description>Bag I/O of the ACLD testbed: rosbag2-layout MCAP bags written, read, described and reindexed.</description>
  <maintainer email="maintainers@acld-testbed.org">ACLD testbed maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>acld_core</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-mcap</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
