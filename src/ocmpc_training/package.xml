<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ocmpc_training</name>
  <version>0.2.0</version>
  <description>Training for every ocmpc model family: the forward models and baselines, the implicit dynamics stage, the correction model and the U-Net segmenter, from recorded or collected push datasets; checkpoints, resume, progress, loss plots, model cards. No rclpy.</description>
  <maintainer email="maintainers@ocmpc.invalid">ocmpc maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>ocmpc_core</exec_depend>
  <exec_depend>ocmpc_models</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <!-- Python wheels not in rosdep (torch, safetensors, h5py, tqdm, matplotlib): see requirements-cell.txt. -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
