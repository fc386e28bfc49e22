cmake_minimum_required(VERSION 3.16)
project(ipcs_msgs NONE)
# C and C++ are needed by the rosidl type-support libraries.
enable_language(C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PendulumState.msg"
  "msg/ActuatorCommand.msg"
  "msg/ControllerStatus.msg"
  "msg/Setpoint.msg"
  "srv/SetStrategy.srv"
  "srv/ApplyDisturbance.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
