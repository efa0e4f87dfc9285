cmake_minimum_required(VERSION 3.16)
project(ladle_twin_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

set(msg_files
  "msg/HoistCommand.msg"
  "msg/LoadCells.msg"
  "msg/LadleAngle.msg"
  "msg/JointFriction.msg"
  "msg/PourState.msg"
  "msg/WeightComparison.msg"
  "msg/ChargeSummary.msg"
  "msg/LadleIdentity.msg"
  "msg/FlowEstimate.msg"
  "msg/PourTarget.msg"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  DEPENDENCIES builtin_interfaces std_msgs
)

if(LADLE_TWIN_FIX_WHEEL_INCLUDES)  # the venv build from the PyPI wheels (setup.py)
  include(${CMAKE_CURRENT_SOURCE_DIR}/wheel_includes.cmake)
  fix_wheel_includes(std_msgs builtin_interfaces service_msgs)
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
