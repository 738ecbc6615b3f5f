<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ocmpc_models</name>
  <version>0.2.0</version>
  <description>The networks of ocmpc and their configs, one place each: the object-centric forward model (crop encoder, Interaction Network, decoder), the w/o IN ablation, the implicit and flow baselines, the analytic model, the correction model, the U-Net segmenter; safetensors + JSON weights I/O. No rclpy.</description>
  <maintainer email="maintainers@ocmpc.invalid">ocmpc maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>ocmpc_core</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- Python wheels not in rosdep (torch, safetensors, h5py, tqdm, matplotlib): see requirements-cell.txt. -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
