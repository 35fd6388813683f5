cmake_minimum_required(VERSION 3.16)
project(tf2_msgs NONE)

# The messages of ROS 2's tf2_msgs (Jazzy), built here because no wheel of it exists: same package
# and type names and the same definitions, so /tf and /tf_static read alike in every ROS tool.
# (Its LookupTransform action and FrameGraph service are left out: nothing here uses them.)
set(TF2_MSGS_INTERFACE_FILES
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
)

enable_language(C CXX)
if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

# As in ctr_interfaces: the generated extensions and typesupport libraries find each other and
# the venv's ROS libraries without LD_LIBRARY_PATH.
set(CMAKE_INSTALL_RPATH "$ORIGIN;$ORIGIN/../../..")
set(CMAKE_INSTALL_RPATH_USE_LINK_PATH TRUE)
set(CMAKE_BUILD_RPATH_USE_ORIGIN TRUE)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${TF2_MSGS_INTERFACE_FILES}
  DEPENDENCIES geometry_msgs
)

# The wheels' *__rosidl_generator_py targets carry the include directories of the machine that
# built them; point them at this build's Python and NumPy (see ctr_interfaces/CMakeLists.txt).
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
get_property(_tf2_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_t IN LISTS _tf2_imported)
  if(_t MATCHES "__rosidl_generator_py$")
    set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES
      "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
