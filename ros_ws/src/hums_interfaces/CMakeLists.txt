# hums_interfaces: the project's own messages (msg/*.msg), built into the project venv by
# scripts/build_interfaces.sh with AMENT_PREFIX_PATH=$VIRTUAL_ENV (no colcon, nothing to source).
cmake_minimum_required(VERSION 3.21)
project(hums_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

# Wheel defect work-around (shared spec ros.md): the PyPI message wheels export
# *__rosidl_generator_py targets whose INTERFACE_INCLUDE_DIRECTORIES point at the wheel
# builder's interpreter under /opt/python/..., which does not exist on this machine and makes
# CMake refuse the target.  Drop every such entry from every imported target.
function(hums_drop_opt_python_includes)
  get_property(_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(_t IN LISTS _targets)
    get_target_property(_dirs ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(_dirs)
      set(_kept "")
      foreach(_d IN LISTS _dirs)
        if(NOT _d MATCHES "^/opt/python/")
          list(APPEND _kept "${_d}")
        endif()
      endforeach()
      set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
endfunction()
hums_drop_opt_python_includes()

set(msg_files
  "msg/Tacho.msg"
  "msg/HypothesisProbabilities.msg"
  "msg/RevolutionDecision.msg"
  "msg/GroundStationVerdict.msg"
)
rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  DEPENDENCIES std_msgs
)
# rosidl_generate_interfaces may pull in further imported targets: clean those too.
hums_drop_opt_python_includes()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
