"""`ros2 launch ocmpc_sim_bridge sim_demo.launch.py` — the simulated cell and the whole ocmpc graph.

For machines with ROS 2 launch (a full apt install). Without it, `ros2 run ocmpc_bringup demo`
starts the same processes (see ocmpc_sim_bridge/demo.py). On the real cell, drop sim_bridge and
goal_publisher: the Kinect driver, a Sawyer push executor and your goal image take their places.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    seed = LaunchConfiguration("seed")
    n_objects = LaunchConfiguration("n_objects")
    scene = {"seed": seed, "n_objects": n_objects}
    return LaunchDescription([
        DeclareLaunchArgument("seed", default_value="0"),
        DeclareLaunchArgument("n_objects", default_value="2"),
        DeclareLaunchArgument("goal_distance_m", default_value="0.15"),
        Node(package="ocmpc_sim_bridge", executable="sim_bridge", parameters=[scene]),
        Node(package="ocmpc_perception", executable="segmentation"),
        Node(package="ocmpc_perception", executable="tracker"),
        Node(package="ocmpc_planner", executable="planner"),
        Node(package="ocmpc_sim_bridge", executable="goal_publisher",
             parameters=[scene, {"goal_distance_m": LaunchConfiguration("goal_distance_m")}]),
    ])
