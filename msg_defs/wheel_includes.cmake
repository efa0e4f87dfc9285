# The ROS 2 Jazzy wheels from PyPI export CMake targets whose include
# directories name the Python of the machine that built them. Drop the
# directories that do not exist here and add this Python's and numpy's, so
# the Python type support compiles. On a regular Jazzy install every listed
# directory exists and this changes nothing.
function(fix_wheel_includes)
  find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
  foreach(pkg ${ARGN})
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
endfunction()
