<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>af_bag</name>
  <version>0.1.0</version>
  <description>rosbag2-compatible mcap bags: writer, reader, repair, recorder node, replay and bag tools.</description>
  <maintainer email="maintainers@af-mirror.org">AF mirror maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>af_core</exec_depend>
  <exec_depend>af_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-mcap-ros2-support</exec_depend>
  <exec_depend>python3-pyarrow</exec_depend>
  <!-- foxglove-sdk (the Foxglove bridge) comes from PyPI: requirements.txt -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
