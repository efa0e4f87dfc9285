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
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  DEPENDENCIES builtin_interfaces std_msgs
)

# The ROS 2 Jazzy wheels from PyPI export CMake targets whose include
# directories name the Python of the machine that built them. Drop the
# directories that do not exist here and add this Python's and numpy's, so
# the Python type support compiles. On a regular Jazzy install every listed
# directory exists and this loop changes nothing.
if(LADLE_TWIN_FIX_WHEEL_INCLUDES)
  find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
  foreach(pkg std_msgs builtin_interfaces service_msgs)
    foreach(tgt
        ${pkg}::${pkg}__rosidl_generator_py
        ${pkg}::${pkg}__rosidl_generator_c
        ${pkg}::${pkg}__rosidl_typesupport_c
        ${pkg}::${pkg}__rosidl_typesupport_fastrtps_c
        ${pkg}::${pkg}__rosidl_typesupport_introspection_c)
      if(TARGET ${tgt})
        get_target_property(dirs ${tgt} INTERFACE_INCLUDE_DIRECTORIES)
        set(kept "")
        if(dirs)
          foreach(d ${dirs})
            if(EXISTS "${d}")
              list(APPEND kept "${d}")
            endif()
          endforeach()
        endif()
        list(APPEND kept ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
        set_target_properties(${tgt} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${kept}")
      endif()
    endforeach()
  endforeach()
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
