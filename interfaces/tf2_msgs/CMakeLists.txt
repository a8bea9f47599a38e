# tf2_msgs/TFMessage for a pip-only venv (scripts/build_tf2_msgs.sh; docs/install.md). A ROS install has the
# real tf2_msgs: this folder is COLCON_IGNOREd so that a workspace build never shadows it.
cmake_minimum_required(VERSION 3.20)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

# The ros-jazzy wheels' exported CMake targets carry the Python include directory of the machine that built them
# (/opt/python/cp311-cp311/include/python3.11). Point every imported target that names such a directory at this
# interpreter's Python and NumPy headers, before rosidl generates the Python extension.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
set(_here_includes ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
get_property(_dirs DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _dirs)
  get_target_property(_inc ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_inc AND "${_inc}" MATCHES "/opt/python/")
    list(FILTER _inc EXCLUDE REGEX "^/opt/python/")
    list(APPEND _inc ${_here_includes})
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_inc}")
  endif()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
