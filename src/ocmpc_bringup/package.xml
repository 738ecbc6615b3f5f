<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ocmpc_bringup</name>
  <version>0.2.0</version>
  <description>Bring-up of ocmpc: the graphs (one list of nodes each) and their parameter files, the launch files, the process runner, the demo, goal images, parameter dumps and the live view.</description>
  <maintainer email="maintainers@ocmpc.invalid">ocmpc maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>ocmpc_core</exec_depend>
  <exec_depend>ocmpc_perception</exec_depend>
  <exec_depend>ocmpc_planner</exec_depend>
  <exec_depend>ocmpc_sim_bridge</exec_depend>
  <exec_depend>ocmpc_recording</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- Python wheels not in rosdep (torch, mujoco, safetensors, h5py, tqdm, foxglove-sdk): see requirements-cell.txt. -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
