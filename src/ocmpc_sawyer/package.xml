<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ocmpc_sawyer</name>
  <version>0.2.0</version>
  <description>Acting: the Sawyer arm's kinematics (joint origins, axes and limits of Rethink Robotics' Apache-2.0 sawyer_description URDF) as a MuJoCo model, and the finger-tip inverse kinematics (mink) the push executor uses.</description>
  <maintainer email="maintainers@ocmpc.invalid">ocmpc maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>ocmpc_core</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- Python wheels not in rosdep (mujoco, mink): see requirements.txt. -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
