cmake_minimum_required(VERSION 3.21)
project(control_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/JointTolerance.msg"
  "msg/JointComponentTolerance.msg"
  "action/FollowJointTrajectory.action"
  DEPENDENCIES action_msgs builtin_interfaces std_msgs trajectory_msgs
)

include(${CMAKE_CURRENT_SOURCE_DIR}/../cmake/drop_missing_include_dirs.cmake)
drop_missing_include_dirs()
ament_export_dependencies(rosidl_default_runtime)
ament_package()
