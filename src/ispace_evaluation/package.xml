<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ispace_evaluation</name>
  <version>0.1.0</version>
  <description>A run's measures and pictures, no ROS: the ideal path, distances to it, curvature, clearance, stalls, the robots' least distance (metrics); the overlay and the error plots (overlay).</description>
  <maintainer email="dev@ispace.invalid">ispace developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ispace_common</exec_depend>
  <exec_depend>ispace_planner</exec_depend>
  <exec_depend>ispace_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
