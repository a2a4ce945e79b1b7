<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ispace_experiments</name>
  <version>0.1.0</version>
  <description>The paper's comparisons regenerated (ispace experiment: one module per experiment, the framework, the report), many runs at once in worker processes (run_pool), and the GSM gain table's tuner (ispace gsm-tune).</description>
  <maintainer email="dev@ispace.invalid">ispace developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ispace_common</exec_depend>
  <exec_depend>ispace_bringup</exec_depend>
  <exec_depend>ispace_evaluation</exec_depend>
  <exec_depend>ispace_sim</exec_depend>
  <exec_depend>ispace_camera</exec_depend>
  <exec_depend>ispace_perception</exec_depend>
  <exec_depend>ispace_planner</exec_depend>
  <exec_depend>ispace_control</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
