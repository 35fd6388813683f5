cmake_minimum_required(VERSION 3.16)
project(ctr_interfaces NONE)

# Messages and services. To add one: drop the file into msg/ or srv/ and add
# one line here.
set(CTR_INTERFACE_FILES
  "msg/TaskReference.msg"
  "msg/ControllerStatus.msg"
  "msg/TipDeflection.msg"
  "srv/SetReference.srv"
  "srv/SetArchitecture.srv"
  "msg/WrenchEstimate.msg"
  "msg/LoopTiming.msg"
)

enable_language(C CXX)
if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

# The generated Python extensions in lib/python3.X/site-packages/ctr_interfaces
# and the typesupport libraries in lib/ find each other (and the ROS libraries
# they were linked against, e.g. the venv's lib/) without LD_LIBRARY_PATH.
set(CMAKE_INSTALL_RPATH "$ORIGIN;$ORIGIN/../../..")
set(CMAKE_INSTALL_RPATH_USE_LINK_PATH TRUE)
set(CMAKE_BUILD_RPATH_USE_ORIGIN TRUE)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${CTR_INTERFACE_FILES}
  DEPENDENCIES std_msgs builtin_interfaces
)

# The ROS wheels export their *__rosidl_generator_py targets with the include
# directories of the machine that built them (/opt/python/...). Point them at
# the Python and NumPy that run this build instead.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
get_property(_ctr_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_t IN LISTS _ctr_imported)
  if(_t MATCHES "__rosidl_generator_py$")
    set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES
      "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
