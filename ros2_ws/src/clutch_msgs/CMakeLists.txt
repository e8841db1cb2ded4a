cmake_minimum_required(VERSION 3.16)
project(clutch_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PowertrainState.msg"
  "msg/FrictionElementState.msg"
  "msg/FrictionElementStates.msg"
  "msg/StickSlipEvent.msg"
  "msg/ApplyPressureCommand.msg"
  "msg/TurbineTorqueCommand.msg"
  "msg/RigDiagnostics.msg"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
