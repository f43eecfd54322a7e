# hums_interfaces: the project's own messages (msg/*.msg). Built into the project venv by
# scripts/build_interfaces.sh (no colcon, nothing to source), or by `colcon build` in ros_ws as an
# overlay; both with AMENT_PREFIX_PATH=$VIRTUAL_ENV (docs/ros.md "colcon workspace").
cmake_minimum_required(VERSION 3.21)
project(hums_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

# Work-around for a defect of the PyPI ROS 2 wheels; the package builds only with it, in the venv
# and in a colcon overlay alike (docs/ros.md, hums_interfaces). The message wheels export
# *__rosidl_generator_py targets whose INTERFACE_INCLUDE_DIRECTORIES name the wheel builder's
# interpreter, /opt/python/cp311-cp311/include/python3.11, which does not exist on this machine.
# Without this, configuring stops with
#   CMake Error: Imported target "std_msgs::std_msgs__rosidl_generator_py" includes non-existent
#   path "/opt/python/cp311-cp311/include/python3.11" in its INTERFACE_INCLUDE_DIRECTORIES.
# The Python type support is compiled against the headers of the interpreter CMake finds (the
# venv's). Drop every /opt/python entry from every imported target; remove this once the wheels
# stop exporting the builder's paths.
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
  "msg/FlightState.msg"
  "msg/RunEvidence.msg"
  "msg/SeverityEstimate.msg"
  "msg/MaintenanceAdvisory.msg"
  "msg/OnsetEstimate.msg"
)
rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  DEPENDENCIES std_msgs
)
# rosidl_generate_interfaces may pull in further imported targets: clean those too.
hums_drop_opt_python_includes()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
