<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>af_experiment</name>
  <version>0.1.0</version>
  <description>The thesis's experiment end to end: profiles, plans, stages run through the live graph, and the report.</description>
  <maintainer email="maintainers@af-mirror.org">AF mirror maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>af_core</exec_depend>
  <exec_depend>af_bag</exec_depend>
  <exec_depend>af_frame</exec_depend>
  <exec_depend>af_perception</exec_depend>
  <exec_depend>af_sim</exec_depend>
  <exec_depend>af_predictor</exec_depend>
  <exec_depend>af_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
