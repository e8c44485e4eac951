cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)

# The standard TF message (ROS 2 Jazzy has no PyPI wheel of tf2_msgs): the same .msg text, hence the same
# type description hash, so tf2 listeners, Foxglove and RViz take /tf and /tf_static from this graph.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
