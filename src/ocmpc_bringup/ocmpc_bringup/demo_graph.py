"""The demo graph in one list: which nodes run, from which package, with which parameters.

`make demo` (ProcessGraph), `launch/sim_demo.launch.py` (ros2 launch) and the full-graph test all
start exactly these nodes. On the real cell, drop `sim_bridge` and `goal_publisher`: the Kinect
driver, the push executor and your goal image take their places. No rclpy here.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

from ocmpc_core import topics

from .security_policy import enclave


@dataclass(frozen=True)
class NodeSpec:
    name: str
    package: str
    executable: str
    parameters: dict[str, object] = field(default_factory=dict)
    arguments: tuple[str, ...] = ()  # command-line arguments before --ros-args
    # (launch argument, value): started only when the argument has this value (ros2 launch)
    when: tuple[str, str] | None = None
    unless: tuple[str, str] | None = None  # ... only when the argument has another value
    namespace: str = ""  # "" : the root namespace; the graph's topic names resolve in it
    # (graph name, the cell's name): the name as a string, or parts to join (launch substitutions)
    remaps: tuple[tuple[str, object], ...] = ()
    # a ROS 2 parameter file loaded before `parameters` (which win): config/sim.yaml, cell.yaml
    params_file: object = None
    # a node that dies is started again this long after (launch's respawn, ProcessGraph's
    # supervision); None: never (a command whose exit is its answer, e.g. a refused goal)
    respawn_delay_s: float | None = 2.0

    def __post_init__(self) -> None:
        if self.when and self.unless:
            raise ValueError(f"{self.name}: a node starts on `when` or `unless`, not both")

    @property
    def enclave(self) -> str:
        """Its SROS2 enclave (`security_policy`), used while ROS_SECURITY_ENABLE=true."""
        return enclave(self.name)

    def ros_args(self, overrides_file: str | None = None) -> list[str]:
        """The parameter file, parameters, remaps, namespace and enclave as `--ros-args` items:
        ['--params-file', path, ..., '-r', 'from:=to', ..., '-r', '__ns:=/ns', '--enclave', e].

        Without a parameter file the parameters are '-p name:=value' items. With one, they must
        travel in `overrides_file` (`overrides_yaml()`, loaded after it): rcl applies a file's
        `/**/<node>` section after every '-p' (those land in its `/**` section, which comes
        first), so a '-p' could not override the file."""
        items = ["--params-file", _joined(self.params_file)] if self.params_file else []
        if self.params_file and self.parameters:
            if overrides_file is None:
                raise ValueError(f"{self.name}: parameters beside a parameter file need an "
                                 "overrides file (NodeSpec.overrides_yaml)")
            items += ["--params-file", str(overrides_file)]
        else:
            items += [i for k, v in self.parameters.items()
                      for i in ("-p", f"{k}:={_ros_value(v)}")]
        items += [i for a, b in self.remaps for i in ("-r", f"{a}:={_joined(b)}")]
        items += ["-r", f"__ns:={self.namespace}"] if self.namespace else []
        return items + ["--enclave", self.enclave]

    def overrides_yaml(self) -> str:
        """This node's own parameters as a parameter file section (`/**/<name>`, the pattern the
        shipped files use, so loaded after them these win)."""
        import yaml

        return yaml.safe_dump({f"/**/{self.name}": {"ros__parameters": dict(self.parameters)}})


def _joined(parts: object) -> str:
    return "".join(map(str, parts)) if isinstance(parts, (list, tuple)) else str(parts)


def _ros_value(value: object) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    return "''" if value == "" else str(value)  # an empty string must be spelled as YAML


DDS_PROFILE = "config/fastdds_shm_frames.xml"  # in share/ocmpc_bringup
SIM_PARAMS, CELL_PARAMS = "sim.yaml", "cell.yaml"  # parameter files in share/ocmpc_bringup/config


def shipped_params(name: str) -> str:
    """The path of a parameter file shipped in share/ocmpc_bringup/config."""
    from ament_index_python.packages import get_package_share_directory

    return os.path.join(get_package_share_directory("ocmpc_bringup"), "config", name)
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def graph_environment(environ: dict[str, str] | None = None) -> dict[str, str]:
    """What every process of the graph needs beyond the caller's environment: the DDS profile
    (`dds_environment`) and headless MuJoCo rendering (MUJOCO_GL=egl unless set: without a
    display GLFW fails and sim_bridge and goal_publisher died at start under `ros2 launch`)."""
    environ = dict(os.environ if environ is None else environ)
    return {**dds_environment(environ),
            **({} if environ.get("MUJOCO_GL") else {"MUJOCO_GL": "egl"})}


def dds_environment(environ: dict[str, str] | None = None) -> dict[str, str]:
    """The environment every process of the graph needs for Kinect-size frames: the shipped Fast
    DDS profile (shared memory large enough for whole frames), unless the user configured Fast DDS
    already (a profile file or FASTDDS_BUILTIN_TRANSPORTS), which is then kept."""
    environ = dict(os.environ if environ is None else environ)
    if any(environ.get(v) for v in (*PROFILE_VARIABLES, "FASTDDS_BUILTIN_TRANSPORTS")):
        return {}
    from ament_index_python.packages import get_package_share_directory

    path = os.path.join(get_package_share_directory("ocmpc_bringup"), DDS_PROFILE)
    return {v: path for v in PROFILE_VARIABLES}


def demo_graph(
    seed: object = 0,
    n_objects: object = 2,
    goal_distance_m: object = 0.15,
    max_steps: object = 40,
    tracker: dict[str, object] | None = None,
    planner: dict[str, object] | None = None,
    camera: dict[str, object] | None = None,
    robot: object = "sawyer",
    record: object = None,
    goal_image: object = None,
    namespace: object = "",
    params_file: object = None,
    live_view: dict[str, object] | None = None,
) -> list[NodeSpec]:
    """The simulated cell and the whole ocmpc graph. Values may be launch substitutions.
    `camera`: the sim camera's parameters (camera, image_width, noise, ...) for the bridge and the
    goal publisher alike (default: the nodes' own, Kinect V2 qhd with noise). `robot` "sawyer"
    (default): the bridge simulates the arm and `push_executor` drives it, as on the real cell;
    "finger": the bridge's floating finger executes pushes itself (fast). `record`: a bag folder
that episode_recorder writes every topic of the episode to (None: no recording). `goal_image`: a
saved goal (`goal_image capture`) published instead of the goal publisher's rendered goal (None or
"": the rendered one).
`namespace`: every node in it (the graph's names are relative: two namespaces, two cells).
`params_file`: loaded by every node before its parameters here (default: the shipped
config/sim.yaml; "" for none). `live_view`: the live view's parameters (None: no live view) — the
cell in Foxglove over WebSocket."""
    scene = {"seed": seed, "n_objects": n_objects, **(camera or {})}
    executor = NodeSpec("push_executor", "ocmpc_sawyer", "push_executor", when=("robot", "sawyer"))
    arm = [] if robot == "finger" else [executor]  # a substitution: the launch file decides
    bag = [] if record in (None, False, "", "false") else [NodeSpec(
        "episode_recorder", "ocmpc_recording", "episode_recorder",
        {"out": record, "pushes_after": topics.TRACKED_OBJECTS},  # the bag starts with an estimate
        when=("record", "true"))]
    live = [] if live_view is None else [NodeSpec(
        "live_view", "ocmpc_bringup", "live_view", dict(live_view), when=("live", "true"))]
    specs = [
        *bag,  # first: it records from the first message on
        *live,
        NodeSpec("sim_bridge", "ocmpc_sim_bridge", "sim_bridge", {**scene, "robot": robot}),
        *arm,
        NodeSpec("segmentation", "ocmpc_perception", "segmentation"),
        NodeSpec("tracker", "ocmpc_perception", "tracker", dict(tracker or {})),
        NodeSpec(
            "planner", "ocmpc_planner", "planner", {"max_steps": max_steps, **(planner or {})}
        ),
        *_goal_source(scene, goal_distance_m, goal_image),
    ]
    return _configured(specs, namespace, SIM_PARAMS if params_file is None else params_file)


def _goal_source(scene: dict, goal_distance_m: object, goal_image: object) -> list[NodeSpec]:
    """The goal publisher (a rendered goal; `goal_image` None or "") or `goal_image publish` of a
    saved goal; for a launch substitution both, each under its launch-time condition."""
    rendered = NodeSpec("goal_publisher", "ocmpc_sim_bridge", "goal_publisher",
                        {**scene, "goal_distance_m": goal_distance_m}, when=("goal_image", ""))
    if goal_image in (None, ""):
        return [rendered]
    path = isinstance(goal_image, (str, Path))  # else a launch substitution
    saved = NodeSpec("goal_image", "ocmpc_bringup", "goal_image", unless=("goal_image", ""),
                     arguments=("publish", str(goal_image) if path else goal_image),
                     respawn_delay_s=None)  # it exits only to refuse the goal: final
    return [saved] if path else [rendered, saved]


def _configured(specs: list[NodeSpec], namespace: object, params_file: object) -> list[NodeSpec]:
    """Every spec in `namespace` with `params_file` (a shipped file's name, a path, a launch
    substitution, or "" for none)."""
    if params_file in (SIM_PARAMS, CELL_PARAMS):
        params_file = shipped_params(params_file)
    return [replace(spec, namespace=namespace, params_file=params_file or None) for spec in specs]


# iai_kinect2's streams under its prefix (e.g. /kinect2/qhd): registered colour and depth
KINECT2_STREAMS = (("camera/color/image_raw", "/image_color_rect"),
                   ("camera/color/camera_info", "/camera_info"),
                   ("camera/depth/image_raw", "/image_depth_rect"),
                   ("camera/depth/camera_info", "/camera_info"))


def cell_graph(
    kinect: object = "/kinect2/qhd",
    controller: object = "/joint_trajectory_controller",
    speed_ratio: object = 0.1,
    max_steps: object = 40,
    namespace: object = "",
    params_file: object = None,
    tf_static: object = "/tf_static",
) -> list[NodeSpec]:
    """The ocmpc nodes on the real cell: segmentation (depth), tracker, planner and push_executor.
    The cell brings the rest: the Kinect V2 driver (its streams under `kinect`), the Sawyer's
    ros2_control `controller`, the camera calibration on /tf_static and the user's goal
    (`goal_image publish`). Values may be launch substitutions (`launch/cell.launch.py`).
    `params_file`: the cell's parameters (default: the shipped config/cell.yaml). `tf_static`:
    where the calibration and the driver's frames are (default the system's /tf_static, also
    for a namespaced graph; `tf_static` for the namespace's own)."""
    camera = tuple((ours, (kinect, suffix)) for ours, suffix in KINECT2_STREAMS)
    tf = (("tf_static", tf_static),)
    specs = [
        NodeSpec("segmentation", "ocmpc_perception", "segmentation", {"method": "depth"},
                 remaps=camera + tf),
        NodeSpec("tracker", "ocmpc_perception", "tracker", remaps=tf),
        NodeSpec("planner", "ocmpc_planner", "planner", {"max_steps": max_steps}, remaps=tf),
        NodeSpec("push_executor", "ocmpc_sawyer", "push_executor",
                 {"speed_ratio": speed_ratio, "controller": controller}, remaps=camera + tf),
    ]
    return _configured(specs, namespace, CELL_PARAMS if params_file is None else params_file)


def recording_graph(
    out_dir: object,
    pushes: object = 300,
    pushes_per_video: object = 10,
    seed: object = 0,
    n_objects: object = 2,
    camera: dict[str, object] | None = None,
    robot: object = "sawyer",
    params_file: object = None,
) -> list[NodeSpec]:
    """The simulated cell recording random pushes (the paper's appendix A) into `out_dir`:
    random_pusher + push_recorder on top of the bridge (+ push_executor with the arm) and
    segmentation. The table is reset every video. On the real cell, drop `sim_bridge` and the
    random pusher's `reset_service` (reset the table by hand; each video is cut at a reset)."""
    scene = {"seed": seed, "n_objects": n_objects, **(camera or {})}
    executor = NodeSpec("push_executor", "ocmpc_sawyer", "push_executor", when=("robot", "sawyer"))
    arm = [] if robot == "finger" else [executor]
    specs = [
        NodeSpec("sim_bridge", "ocmpc_sim_bridge", "sim_bridge", {**scene, "robot": robot}),
        *arm,
        NodeSpec("segmentation", "ocmpc_perception", "segmentation"),
        NodeSpec("push_recorder", "ocmpc_recording", "push_recorder",
                 {"out_dir": out_dir, "pushes_per_video": pushes_per_video}),
        NodeSpec("random_pusher", "ocmpc_recording", "random_pusher",
                 {"pushes": pushes, "seed": seed, "reset_service": "sim/reset",
                  "reset_every": pushes_per_video}),
    ]
    return _configured(specs, "", SIM_PARAMS if params_file is None else params_file)
