<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ispace_bag</name>
  <version>0.1.0</version>
  <description>rosbag2 bags without rosbag2, on the rosbags library: the recorder and player nodes, the bag writer and checking reader, QoS between rclpy and the bag; ispace record, ispace replay, ispace bag info.</description>
  <maintainer email="dev@ispace.invalid">ispace developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ispace_common</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-numpy</test_depend>
  <test_depend>python3-opencv</test_depend>
  <test_depend>geometry_msgs</test_depend>
  <test_depend>nav_msgs</test_depend>
  <test_depend>sensor_msgs</test_depend>
  <test_depend>std_msgs</test_depend>
  <test_depend>ispace_sim</test_depend>
  <test_depend>ispace_camera</test_depend>
  <test_depend>ispace_perception</test_depend>
  <test_depend>ispace_planner</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
