<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>af_perception</name>
  <version>0.1.0</version>
  <description>Observer RGB-D camera model and renderer, colour-blob detector, camera and detector nodes.</description>
  <maintainer email="maintainers@af-mirror.org">AF mirror maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>af_core</exec_depend>
  <exec_depend>af_msgs</exec_depend>
  <exec_depend>af_frame</exec_depend>
  <exec_depend>af_sim</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-pybullet</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
