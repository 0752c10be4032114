<?xml version="1.0"?>
<package format="3">
  <name>panda_emulation</name>
  <version>0.1.0</version>
  <description>The emulated world: a MuJoCo Panda on the table that executes the skills, its controllers and arm-level motions, the emulated cameras with their sensor model, and the calibration cell. Plain Python, no ROS.</description>
  <maintainer email="maintainers@mde-planner.org">MDE planner maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>mde_core</exec_depend>
  <export><build_type>ament_python</build_type></export>
</package>
