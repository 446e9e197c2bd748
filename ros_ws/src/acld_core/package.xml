<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>acld_core</name>
  <version>0.1.0</version>
  <description>The rclpy-free foundation every ACLD testbed package imports: the contract (topics, axes, units, treatments, laws, file formats), one linear-systems module, the aligned signal type.</description>
  <maintainer email="maintainers@acld-testbed.org">ACLD testbed maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
