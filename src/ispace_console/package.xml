<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ispace_console</name>
  <version>0.1.0</version>
  <description>The operator's console in the browser (ispace console): the live view with the edge map, field, paths and robots; goals by a click; link controls; stop-all.</description>
  <maintainer email="dev@ispace.invalid">ispace developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ispace_common</exec_depend>
  <exec_depend>ispace_bringup</exec_depend>
  <exec_depend>ispace_planner</exec_depend>
  <exec_depend>ispace_perception</exec_depend>
  <exec_depend>ispace_delay</exec_depend>
  <exec_depend>ispace_sim</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-aiohttp</exec_depend>

  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-yaml</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
