# composition_interfaces for a venv built from the ROS 2 Jazzy wheels on PyPI, which have none
# (launch_ros imports it): upstream's build (ros2/rcl_interfaces, branch jazzy) over its srv/
# files, which `make` copies here from ../shared/vendor, with the wheels' include fix and without
# the linter tests. A real Jazzy install has the package: colcon skips this folder (COLCON_IGNORE).
cmake_minimum_required(VERSION 3.16)
project(composition_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(rcl_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "srv/LoadNode.srv"
  "srv/ListNodes.srv"
  "srv/UnloadNode.srv"
  DEPENDENCIES rcl_interfaces
)

if(LADLE_TWIN_FIX_WHEEL_INCLUDES)
  include(${CMAKE_CURRENT_SOURCE_DIR}/../wheel_includes.cmake)
  fix_wheel_includes(rcl_interfaces builtin_interfaces service_msgs)
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
