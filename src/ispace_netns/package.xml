<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ispace_netns</name>
  <version>0.1.0</version>
  <description>Two hosts on one machine: a pair of Linux network namespaces joined by a veth (ip, iproute2), for the split runs and the tests of the Zenoh links.</description>
  <maintainer email="dev@ispace.invalid">ispace developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ispace_common</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>ispace_bringup</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
