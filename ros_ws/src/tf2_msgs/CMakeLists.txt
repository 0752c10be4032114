# tf2_msgs rebuilt from its published ROS 2 Jazzy definition (ros2/geometry2), because the PyPI
# wheels of Jazzy do not ship it. The messages are field for field the published ones, so their
# RIHS01 type hashes are the real ones (tests/viz/test_tf2_msgs.py checks them) and other ROS
# tools accept /tf and /tf_static from this graph. Only the messages: the FrameGraph service and
# the LookupTransform action (tf2's buffer server) are not used here.
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
