<?xml version="1.0"?>
<package format="3">
  <name>mde_core</name>
  <version>0.1.0</version>
  <description>The shared vocabulary: world states, skill calls, skills and their phases, tasks and their files, scene and camera geometry, the emulated world's physics file, ROS message conversion and the node runner.</description>
  <maintainer email="maintainers@mde-planner.org">MDE planner maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>mde_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <export><build_type>ament_python</build_type></export>
</package>
