"""One list of the demo graph: the demo, the launch file and the full-graph test start the same
nodes.
"""

import sys
import types
from pathlib import Path

import pytest
import yaml

from ocmpc_bringup.demo_graph import (
    CELL_PARAMS,
    SIM_PARAMS,
    NodeSpec,
    demo_graph,
    shipped_params,
)

ROOT = Path(__file__).resolve().parents[1]


def test_parameters_become_ros_args():
    spec = NodeSpec(
        "n",
        "p",
        "e",
        {"seed": 3, "goal_distance_m": 0.08, "associate": False, "forward_model": "x"},
    )
    assert spec.ros_args() == [
        "-p",
        "seed:=3",
        "-p",
        "goal_distance_m:=0.08",
        "-p",
        "associate:=false",
        "-p",
        "forward_model:=x",
        "--enclave", "/ocmpc/n",  # its SROS2 enclave: ignored until ROS_SECURITY_ENABLE=true
    ]
    assert NodeSpec("n", "p", "e").ros_args() == ["--enclave", "/ocmpc/n"]
    assert NodeSpec("n", "p", "e", {"correction_model": ""}).ros_args() == [
        "-p",
        "correction_model:=''",
        "--enclave", "/ocmpc/n",
    ]


def test_beside_a_parameter_file_a_nodes_own_values_travel_in_a_file_loaded_after_it():
    """rcl applies a file's `/**/<node>` section after every -p, so -p cannot override it."""
    spec = NodeSpec("planner", "p", "e", {"max_steps": 7, "compile": False},
                    params_file="/cfg/sim.yaml")
    with pytest.raises(ValueError, match="planner: parameters beside a parameter file"):
        spec.ros_args()
    assert spec.ros_args("/logs/planner.params.yaml") == [
        "--params-file", "/cfg/sim.yaml", "--params-file", "/logs/planner.params.yaml",
        "--enclave", "/ocmpc/planner"]
    assert yaml.safe_load(spec.overrides_yaml()) == {
        "/**/planner": {"ros__parameters": {"max_steps": 7, "compile": False}}}
    assert NodeSpec("tracker", "p", "e", params_file="/cfg/sim.yaml").ros_args() == [
        "--params-file", "/cfg/sim.yaml", "--enclave", "/ocmpc/tracker"]


def test_the_graph_has_the_five_nodes_with_one_scene():
    graph = demo_graph(
        seed=7, n_objects=3, goal_distance_m=0.1, max_steps=9, tracker={"associate": True},
        robot="finger",
    )
    assert [(s.name, s.package, s.executable) for s in graph] == [
        ("sim_bridge", "ocmpc_sim_bridge", "sim_bridge"),
        ("segmentation", "ocmpc_perception", "segmentation"),
        ("tracker", "ocmpc_perception", "tracker"),
        ("planner", "ocmpc_planner", "planner"),
        ("goal_publisher", "ocmpc_sim_bridge", "goal_publisher"),
    ]
    by_name = {s.name: s.parameters for s in graph}
    assert by_name["sim_bridge"] == {"seed": 7, "n_objects": 3, "robot": "finger"}
    assert by_name["goal_publisher"] == {"seed": 7, "n_objects": 3, "goal_distance_m": 0.1}
    assert by_name["planner"] == {"max_steps": 9} and by_name["tracker"] == {"associate": True}
    # with the arm: the bridge simulates it and push_executor drives it, as on the real cell
    arm = demo_graph()  # the default, as on the real cell
    assert [s.name for s in arm][:2] == ["sim_bridge", "push_executor"]
    assert arm[0].parameters["robot"] == "sawyer" and arm[1].when == ("robot", "sawyer")


class LaunchConfiguration:
    """Stand-in for launch's LaunchConfiguration: equal when it names the same argument."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs

    def __eq__(self, other):
        return isinstance(other, LaunchConfiguration) and self.args == other.args

    __hash__ = None


def launch_description(monkeypatch, launch_file: str):
    """ros2 launch is not installable here: stand-ins record what a launch file builds; returns
    (declared arguments -> defaults, the Node actions' keyword arguments)."""

    class Recorded:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class Equals(Recorded):
        pass

    class NotEquals(Recorded):
        pass

    class IfCondition(Recorded):
        """Jazzy's condition on a substitution: `kind` and `args` say which and of what."""

        @property
        def kind(self):
            return type(self.args[0]).__name__

        @property
        def compared(self):
            left, right = self.args[0].args
            return (left.args[0], right)

    stubs = {
        "launch": {"LaunchDescription": Recorded},
        "launch.actions": {"DeclareLaunchArgument": Recorded},
        "launch.conditions": {"IfCondition": IfCondition},  # the deprecated ones: absent
        "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration,
                                 "EqualsSubstitution": Equals,
                                 "NotEqualsSubstitution": NotEquals},
        "launch_ros.actions": {"Node": Recorded},
    }
    for name, attrs in {**stubs, "launch_ros": {}}.items():
        module = types.ModuleType(name)
        for k, v in attrs.items():
            setattr(module, k, v)
        monkeypatch.setitem(sys.modules, name, module)
    monkeypatch.delenv("MUJOCO_GL", raising=False)  # a user's shell on a machine without display
    path = ROOT / "src" / "ocmpc_bringup" / "launch" / launch_file
    namespace: dict = {}
    exec(compile(path.read_text(), str(path), "exec"), namespace)
    actions = namespace["generate_launch_description"]().args[0]
    arguments = [a for a in actions if "default_value" in a.kwargs]
    # `ros2 launch -s` says "no description given" for an argument without one
    undescribed = [a.args[0] for a in arguments if not a.kwargs.get("description")]
    assert not undescribed, f"{launch_file}: arguments without a description: {undescribed}"
    declared = {a.args[0]: a.kwargs["default_value"] for a in arguments}
    return declared, [a.kwargs for a in actions if "executable" in a.kwargs]


def test_the_launch_file_starts_the_demo_graph(monkeypatch):
    declared, nodes = launch_description(monkeypatch, "sim_demo.launch.py")
    assert declared == {
        "seed": "0",
        "n_objects": "2",
        "goal_distance_m": "0.15",
        "max_steps": "40",
        "robot": "sawyer",
        "record": "false",
        "push_subscribers": "1",
        "live": "false",
        "goal_image": "",
        "namespace": "",
        "params_file": shipped_params(SIM_PARAMS),
    }
    expected = demo_graph(**{k: LaunchConfiguration(k) for k in declared
                             if k not in ("record", "push_subscribers", "live")},
                          planner={"push_subscribers": LaunchConfiguration("push_subscribers")},
                          record="out/episode_bag", live_view={})
    assert [(n["name"], n["package"], n["executable"]) for n in nodes] == [
        (s.name, s.package, s.executable) for s in expected
    ]
    # every node loads the parameter file first, then its own parameters (which win)
    assert [n["parameters"] for n in nodes] == [
        [LaunchConfiguration("params_file"), s.parameters] for s in expected]
    # push_executor only with the arm, episode_recorder only with record:=true; the rendered
    # goal unless goal_image:= names a saved one, which is then published (its path an argument)
    conditions = {n["name"]: n["condition"] for n in nodes}
    assert conditions["push_executor"].compared == ("robot", "sawyer")
    assert conditions["episode_recorder"].compared == ("record", "true")
    assert conditions["live_view"].compared == ("live", "true")
    assert conditions["goal_publisher"].compared == ("goal_image", "")
    assert conditions["goal_image"].kind == "NotEquals"
    assert conditions["goal_image"].compared == ("goal_image", "")
    saved = next(n for n in nodes if n["name"] == "goal_image")
    assert saved["arguments"] == ["publish", LaunchConfiguration("goal_image")]
    assert conditions["goal_publisher"].kind == "Equals"
    # a node that dies is started again, but `goal_image publish`, which exits only to refuse
    respawned = {n["name"]: (n["respawn"], n["respawn_delay"]) for n in nodes}
    assert respawned.pop("goal_image") == (False, 0.0)
    assert set(respawned.values()) == {(True, 2.0)}, respawned
    # headless: MuJoCo renders through EGL in the launched processes (no display needed)
    assert all(n["additional_env"]["MUJOCO_GL"] == "egl" for n in nodes)
    # each in its SROS2 enclave (config/sros2_policy.xml), used once security is enabled
    assert all(n["ros_arguments"] == ["--enclave", f"/ocmpc/{n['name']}"] for n in nodes)
    gated = ("push_executor", "episode_recorder", "live_view", "goal_publisher", "goal_image")
    assert all(c is None for name, c in conditions.items() if name not in gated)
    # namespace:= puts every node in it
    assert all(n["namespace"] == LaunchConfiguration("namespace") for n in nodes)
    assert "episode_recorder" not in [s.name for s in demo_graph()]  # off unless asked for
    # outside launch, one goal source: the rendered goal, or the saved one
    assert [s.name for s in demo_graph()][-1] == "goal_publisher"
    assert [s.name for s in demo_graph(goal_image="")][-1] == "goal_publisher"
    last = demo_graph(goal_image=Path("/goals/a.png"))[-1]
    assert (last.name, last.arguments) == ("goal_image", ("publish", "/goals/a.png"))
    assert "goal_publisher" not in [s.name for s in demo_graph(goal_image="/goals/a.png")]


def test_one_camera_setting_reaches_the_bridge_and_the_goal_publisher():
    graph = demo_graph(camera={"camera": "kinect2_hd", "noise": "none"})
    by_name = {s.name: s.parameters for s in graph}
    for name in ("sim_bridge", "goal_publisher"):
        assert by_name[name]["camera"] == "kinect2_hd" and by_name[name]["noise"] == "none"
    assert "camera" not in by_name["planner"] and "camera" not in by_name["tracker"]


def test_the_graph_gets_the_shipped_fast_dds_profile_unless_one_is_configured():
    import xml.etree.ElementTree as ET

    from ocmpc_bringup.demo_graph import PROFILE_VARIABLES, dds_environment

    env = dds_environment({"PATH": "/usr/bin"})
    assert set(env) == set(PROFILE_VARIABLES)
    root = ET.parse(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).getroot()  # installed and well-formed
    sizes = [int(e.text) for e in root.iter() if e.tag.endswith("segment_size")]
    assert sizes and min(sizes) >= 16 * 2**20  # whole hd frames fit in shared memory
    # a user's own Fast DDS configuration is kept
    assert dds_environment({"FASTRTPS_DEFAULT_PROFILES_FILE": "/my/profile.xml"}) == {}
    assert dds_environment({"FASTDDS_BUILTIN_TRANSPORTS": "LARGE_DATA"}) == {}


def test_the_graph_renders_headless_unless_the_user_chose_a_gl_backend():
    from ocmpc_bringup.demo_graph import graph_environment

    assert graph_environment({"PATH": "/usr/bin"})["MUJOCO_GL"] == "egl"
    assert "MUJOCO_GL" not in graph_environment({"MUJOCO_GL": "glfw", "DISPLAY": ":0"})


def test_the_demo_summary_counts_what_the_executor_did():
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    from ocmpc_bringup.demo import execution_summary
    from ocmpc_core.push_answer import PushAnswer

    def status(level, push_s, frame_s=None):
        values = [KeyValue(key="push_stamp", value=f"{push_s:.9f}")]
        if frame_s is not None:
            values.append(KeyValue(key="frame_stamp", value=f"{frame_s:.9f}"))
        return PushAnswer.from_status(DiagnosticStatus(level=level, values=values))

    answers = [status(DiagnosticStatus.OK, 10.0, 15.0), status(DiagnosticStatus.OK, 20.0, 26.0),
               status(DiagnosticStatus.WARN, 30.0), status(DiagnosticStatus.ERROR, 31.0), None]
    arm = [DiagnosticStatus(values=[KeyValue(key=k, value=v) for k, v in
                                    (("trajectories", "3"), ("rejected", "0"),
                                     ("link_contacts", "2"))])]
    s = execution_summary(answers, arm)
    assert (s["pushes_executed"], s["pushes_not_executed"], s["pushes_rejected"],
            s["pushes_unanswered"]) == (2, 1, 1, 1)
    assert abs(s["push_wall_s_median"] - 5.5) < 1e-6
    assert (s["arm_trajectories"], s["arm_link_contacts"]) == (3, 2)
    assert execution_summary([], [])["arm_link_contacts"] is None  # the finger: no arm status


def test_a_saved_goal_takes_the_goal_publishers_place():
    graph = demo_graph(goal_image="/cell/goal.png")
    names = [s.name for s in graph]
    assert "goal_publisher" not in names and names[-1] == "goal_image"
    spec = graph[-1]
    assert (spec.package, spec.executable, spec.arguments) == (
        "ocmpc_bringup", "goal_image", ("publish", "/cell/goal.png"))
    assert all(s.arguments == () for s in demo_graph())  # the default graph passes none


def test_the_cell_launch_file_starts_the_cell_graph_with_the_kinect_and_controller_remaps(
        monkeypatch):
    from ocmpc_bringup.demo_graph import cell_graph

    declared, nodes = launch_description(monkeypatch, "cell.launch.py")
    assert declared == {"namespace": "", "kinect": "/kinect2/qhd",
                        "controller": "/joint_trajectory_controller", "speed_ratio": "0.1",
                        "max_steps": "40", "tf_static": "/tf_static",
                        "params_file": shipped_params(CELL_PARAMS)}
    assert all(n["parameters"][0] == LaunchConfiguration("params_file") for n in nodes)
    assert [n["name"] for n in nodes] == ["segmentation", "tracker", "planner", "push_executor"]
    assert all(n["respawn"] and n["respawn_delay"] == 2.0 for n in nodes)
    assert all(n["namespace"] == LaunchConfiguration("namespace") for n in nodes)
    kinect = LaunchConfiguration("kinect")
    seg = dict(nodes[0]["remappings"])
    assert seg["camera/color/image_raw"] == [kinect, "/image_color_rect"]
    assert seg["camera/depth/image_raw"] == [kinect, "/image_depth_rect"]
    executor = dict(nodes[3]["remappings"])
    assert executor["camera/depth/image_raw"] == [kinect, "/image_depth_rect"]
    assert nodes[3]["parameters"][1]["controller"] == LaunchConfiguration("controller")
    # the same list without launch: what ProcessGraph passes on the command line
    args = {s.name: s.ros_args(f"/tmp/{s.name}.params.yaml")
            for s in cell_graph(namespace="/cell_a")}
    assert args["segmentation"][-4:] == ["-r", "__ns:=/cell_a", "--enclave",
                                         "/ocmpc/segmentation"]
    # the shipped file first, then the node's own values in a file of their own (which wins)
    assert args["segmentation"][:4] == ["--params-file", shipped_params(CELL_PARAMS),
                                        "--params-file", "/tmp/segmentation.params.yaml"]
    assert args["tracker"][:2] == ["--params-file", shipped_params(CELL_PARAMS)]
    assert "camera/color/image_raw:=/kinect2/qhd/image_color_rect" in args["segmentation"]
    # a namespaced cell still reads the system's calibration and driver frames
    assert all("tf_static:=/tf_static" in a for a in args.values())
    executor = [s for s in cell_graph(namespace="/cell_a") if s.name == "push_executor"][0]
    assert executor.parameters["controller"] == "/joint_trajectory_controller"  # not namespaced
