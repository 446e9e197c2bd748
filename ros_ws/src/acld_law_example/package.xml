<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>acld_law_example</name>
  <version>0.1.0</version>
  <description>An example plug-in control law for the ACLD controller node: positive position feedback on the first mode. The template to copy for your own law.</description>
  <maintainer email="maintainers@acld-testbed.org">ACLD testbed maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>

  <test_depend>acld_controller</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
