cmake_minimum_required(VERSION 3.19)
project(og_interfaces_msgs)

find_package(ament_cmake REQUIRED)
# Repairs include paths hard-coded by the PyPI ROS wheels; a no-op with an apt install.
include(cmake/og_repair_wheel_include_dirs.cmake)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Landmark.msg"
  "msg/Obstacle.msg"
  "msg/PlanningProblem.msg"
  "msg/BeliefComponent.msg"
  "msg/BeliefState.msg"
  "msg/BeliefTrajectory.msg"
  "msg/RangeMeasurement.msg"
  "msg/ControlCommand.msg"
  "msg/RobotInfo.msg"
  "msg/ExecutionEvent.msg"
  "srv/Plan.srv"
  "srv/ResetRobot.srv"
  "action/Execute.action"
  "action/PlanTrajectory.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
