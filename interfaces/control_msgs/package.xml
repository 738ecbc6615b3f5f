<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>control_msgs</name>
  <version>5.8.0</version>
  <description>
    Stand-in for ROS 2 Jazzy's control_msgs where the environment lacks it (the PyPI ROS
    wheels): FollowJointTrajectory and the tolerances it names only, defined field for field as
    upstream's 5.x so the type hashes match a real controller's. An apt install has the real
    package; `make build` builds this one only when no control_msgs is importable.
  </description>
  <maintainer email="maintainers@ocmpc.invalid">ocmpc maintainers</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>trajectory_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
