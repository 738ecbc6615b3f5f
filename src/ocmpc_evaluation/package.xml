<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ocmpc_evaluation</name>
  <version>0.2.0</version>
  <description>Evaluation of ocmpc: the closed-loop benchmark with its scenarios, metrics and report, model evaluations and speed benchmarks.</description>
  <maintainer email="maintainers@ocmpc.invalid">ocmpc maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>ocmpc_core</exec_depend>
  <exec_depend>ocmpc_models</exec_depend>
  <exec_depend>ocmpc_training</exec_depend>
  <exec_depend>ocmpc_perception</exec_depend>
  <exec_depend>ocmpc_planner</exec_depend>
  <exec_depend>ocmpc_sim_bridge</exec_depend>
  <exec_depend>ocmpc_sawyer</exec_depend>
  <exec_depend>ocmpc_bringup</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- Python wheels not in rosdep (torch, mujoco, safetensors, h5py, tqdm): see requirements.txt. -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
