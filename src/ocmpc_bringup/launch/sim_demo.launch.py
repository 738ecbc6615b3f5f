"""`ros2 launch ocmpc_bringup sim_demo.launch.py` — the simulated cell and the whole ocmpc graph.

For machines with ROS 2 launch (a full apt install). Without it, `ros2 run ocmpc_bringup demo`
starts the same processes. Both take the node list from `ocmpc_bringup.demo_graph`.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import LaunchConfigurationEquals
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from ocmpc_bringup.demo_graph import dds_environment, demo_graph

ARGUMENTS = {"seed": "0", "n_objects": "2", "goal_distance_m": "0.15", "max_steps": "40",
             "robot": "sawyer",  # robot:=finger: the bridge's floating finger, no push_executor
             "record": "false",  # record:=true: every topic to the bag folder out/episode_bag
             # the planner's first push waits for this many subscribers: the executor, + 1 with
             # record:=true (or any monitor that must see every push)
             "push_subscribers": "1"}


def generate_launch_description() -> LaunchDescription:
    values = {name: LaunchConfiguration(name) for name in ARGUMENTS}
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default) for name, default in ARGUMENTS.items()]
        + [
            Node(
                package=spec.package,
                executable=spec.executable,
                name=spec.name,
                parameters=[spec.parameters],
                arguments=list(spec.arguments),
                namespace=spec.namespace,
                output="screen",
                additional_env=dds_environment(),  # Kinect frames through shared memory
                condition=LaunchConfigurationEquals(*spec.when) if spec.when else None,
            )
            for spec in demo_graph(**{k: v for k, v in values.items()
                                      if k not in ("record", "push_subscribers")},
                                   planner={"push_subscribers": values["push_subscribers"]},
                                   record="out/episode_bag")
        ]
    )
