cmake_minimum_required(VERSION 3.21)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

include(${CMAKE_CURRENT_SOURCE_DIR}/../cmake/drop_missing_include_dirs.cmake)
drop_missing_include_dirs()
ament_export_dependencies(rosidl_default_runtime)
ament_package()
