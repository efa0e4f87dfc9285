# tf2_msgs/TFMessage for a venv built from the ROS 2 Jazzy wheels on PyPI, which have no
# tf2_msgs: the same definition as upstream's (ros2/geometry2), so the same type on the wire.
# A real Jazzy install has tf2_msgs: colcon skips this folder (COLCON_IGNORE).
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

if(LADLE_TWIN_FIX_WHEEL_INCLUDES)
  include(${CMAKE_CURRENT_SOURCE_DIR}/../wheel_includes.cmake)
  fix_wheel_includes(geometry_msgs std_msgs builtin_interfaces service_msgs)
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
