<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ocmpc_perception</name>
  <version>0.2.0</version>
  <description>Seeing for ocmpc: segmentation, correction model and tracking, with their nodes and trainers.</description>
  <maintainer email="maintainers@ocmpc.invalid">ocmpc maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>ocmpc_core</exec_depend>
  <exec_depend>ocmpc_models</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <!-- Python wheels not in rosdep (torch, mujoco, safetensors, h5py, tqdm): see requirements.txt. -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
