"""`ros2 launch ocmpc_bringup cell.launch.py` — the ocmpc nodes on the real Sawyer + Kinect V2.

Starts segmentation (depth), tracker, planner and push_executor (`ocmpc_bringup.demo_graph.
cell_graph`) with the Kinect V2 driver's streams remapped onto the graph's camera topics and the
executor's trajectories onto the Sawyer's ros2_control controller (its FollowJointTrajectory
action). The cell brings the driver, the controller, the camera calibration on /tf_static and the
goal (`ros2 run ocmpc_bringup goal_image publish goal.png`). `namespace:=cell_a` puts every node
(and so every graph topic) under /cell_a: two cells in one ROS domain each talk only to themselves.
docs/real_cell.md walks through it.
"""

from ocmpc_bringup.demo_graph import CELL_PARAMS, cell_graph, shipped_params
from ocmpc_bringup.launch_actions import launch_description

ARGUMENTS = {  # name: (default, what `ros2 launch -s` says of it)
    "namespace": ("", "every node (and graph topic) under this namespace, e.g. cell_a"),
    "kinect": ("/kinect2/qhd", "the Kinect V2 driver's prefix (iai_kinect2): qhd registered "
               "colour + depth"),
    "controller": ("/joint_trajectory_controller", "the Sawyer's ros2_control "
                   "JointTrajectoryController: its FollowJointTrajectory action and topic"),
    "speed_ratio": ("0.1", "share of the joint velocity limits: start slow on the real arm"),
    "max_steps": ("40", "push budget per episode"),
    "tf_static": ("/tf_static", "the calibration's and the driver's frames: the system's, also "
                  "under namespace:="),
    "params_file": (shipped_params(CELL_PARAMS), "every node's parameters (push envelope, "
                    "table_z, frames, ...): copy and edit for your cell"),
}


def generate_launch_description():
    return launch_description(ARGUMENTS, lambda values: cell_graph(**values))
