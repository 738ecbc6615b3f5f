"""`ros2 launch ocmpc_bringup sim_demo.launch.py` — the simulated cell and the whole ocmpc graph.

For machines with ROS 2 launch (a full apt install). Without it, `ros2 run ocmpc_bringup demo`
starts the same processes. Both take the node list from `ocmpc_bringup.demo_graph`.
"""

from ocmpc_bringup.demo_graph import SIM_PARAMS, demo_graph, shipped_params
from ocmpc_bringup.launch_actions import launch_description

ARGUMENTS = {"seed": "0", "n_objects": "2", "goal_distance_m": "0.15", "max_steps": "40",
             "robot": "sawyer",  # robot:=finger: the bridge's floating finger, no push_executor
             "record": "false",  # record:=true: every topic to the bag folder out/episode_bag
             # the planner's first push waits for this many subscribers: the executor, + 1 with
             # record:=true (or any monitor that must see every push)
             "push_subscribers": "1",
             "live": "false",  # live:=true: the cell in Foxglove, ws://127.0.0.1:8765 (live_view)
             # goal_image:=goal.png: a saved goal (`goal_image capture`) instead of a rendered one
             "goal_image": "",
             "namespace": "",  # namespace:=cell_a: every node (and graph topic) under /cell_a
             "params_file": shipped_params(SIM_PARAMS)}  # every node's parameters


def generate_launch_description():
    return launch_description(ARGUMENTS, lambda values: demo_graph(
        **{k: v for k, v in values.items() if k not in ("record", "push_subscribers", "live")},
        planner={"push_subscribers": values["push_subscribers"]}, record="out/episode_bag",
        live_view={}))
