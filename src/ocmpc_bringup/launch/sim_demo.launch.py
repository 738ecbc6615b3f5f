"""`ros2 launch ocmpc_bringup sim_demo.launch.py` — the simulated cell and the whole ocmpc graph.

For machines with ROS 2 launch (a full apt install). Without it, `ros2 run ocmpc_bringup demo`
starts the same processes. Both take the node list from `ocmpc_bringup.demo_graph`.
"""

from ocmpc_bringup.demo_graph import SIM_PARAMS, demo_graph, shipped_params
from ocmpc_bringup.launch_actions import launch_description

ARGUMENTS = {  # name: (default, what `ros2 launch -s` says of it)
    "seed": ("0", "scene seed of the simulated cell (and its goal)"),
    "n_objects": ("2", "objects on the table"),
    "goal_distance_m": ("0.15", "how far each object's goal is from where it starts (m)"),
    "max_steps": ("40", "push budget of the episode"),
    "robot": ("sawyer", "sawyer: the arm behind push_executor, as on the real cell; finger: the "
              "bridge's floating finger executes pushes itself (fast)"),
    "record": ("false", "true: every topic to the bag folder out/episode_bag"),
    "push_subscribers": ("1", "the planner's first push waits for this many subscribers: the "
                         "executor, + 1 with record:=true (or any monitor that must see every "
                         "push)"),
    "live": ("false", "true: the cell in Foxglove, ws://127.0.0.1:8765 (live_view)"),
    "goal_image": ("", "a saved goal (goal_image capture) to publish instead of the rendered "
                   "one"),
    "namespace": ("", "every node (and graph topic) under this namespace, e.g. cell_a"),
    "params_file": (shipped_params(SIM_PARAMS), "every node's parameters (copy and edit)"),
}


def generate_launch_description():
    return launch_description(ARGUMENTS, lambda values: demo_graph(
        **{k: v for k, v in values.items() if k not in ("record", "push_subscribers", "live")},
        planner={"push_subscribers": values["push_subscribers"]}, record="out/episode_bag",
        live_view={}))
