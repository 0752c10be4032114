cmake_minimum_required(VERSION 3.16)
project(mde_interfaces C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ObjectState.msg"
  "msg/WorldState.msg"
  "msg/SkillCall.msg"
  "msg/Transition.msg"
  "srv/PredictTransitions.srv"
  "srv/EstimateDeviation.srv"
  "srv/ResetScene.srv"
  "srv/SettleWorld.srv"
  "action/ExecuteSkill.action"
  "action/PlanTask.action"
  "action/MoveTool.action"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
