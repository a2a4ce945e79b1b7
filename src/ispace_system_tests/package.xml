<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ispace_system_tests</name>
  <version>0.1.0</version>
  <description>The system tests of ispace: the whole loop in every mode, the commands as processes, the package manifests and the docs.</description>
  <maintainer email="dev@ispace.invalid">ispace developers</maintainer>
  <license>Apache-2.0</license>

  <test_depend>builtin_interfaces</test_depend>
  <test_depend>ispace_bringup</test_depend>
  <test_depend>ispace_camera</test_depend>
  <test_depend>ispace_common</test_depend>
  <test_depend>ispace_control</test_depend>
  <test_depend>ispace_evaluation</test_depend>
  <test_depend>ispace_experiments</test_depend>
  <test_depend>ispace_netns</test_depend>
  <test_depend>ispace_perception</test_depend>
  <test_depend>ispace_sim</test_depend>
  <test_depend>ispace_zenoh</test_depend>
  <test_depend>rclpy</test_depend>
  <test_depend>diagnostic_msgs</test_depend>
  <test_depend>geometry_msgs</test_depend>
  <test_depend>nav_msgs</test_depend>
  <test_depend>sensor_msgs</test_depend>
  <test_depend>std_msgs</test_depend>
  <test_depend>python3-numpy</test_depend>
  <test_depend>python3-opencv</test_depend>
  <test_depend>python3-yaml</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
