<?xml version="1.0"?>
<package format="3">
  <name>panda_bridge</name>
  <version>0.1.0</version>
  <description>Executes skills on a MuJoCo-emulated Panda or on a real one through franka-interface.</description>
  <maintainer email="maintainers@mde-planner.org">MDE planner maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>mde_interfaces</exec_depend>
  <exec_depend>mde_core</exec_depend>
  <exec_depend>panda_emulation</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <export><build_type>ament_python</build_type></export>
</package>
