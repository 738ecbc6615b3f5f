"""The Kinect-size camera through the graph: another resolution end to end, a belief the camera
contradicts, and camera input of the wrong size."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from sensor_msgs.msg import CameraInfo, Image
from tf2_msgs.msg import TFMessage

from ocmpc_bringup.demo_graph import demo_graph
from ocmpc_bringup.process_graph import ProcessGraph
from ocmpc_core import image_codec, qos, topics
from ocmpc_core.camera_model import CameraModel
from ocmpc_core.model_view import MODEL_SIZE, ModelView
from ocmpc_core.pose_messages import add_tf_message, msg_to_poses
from ocmpc_core.stamps import stamp_key
from ocmpc_core.static_transforms import StaticTransforms
from ocmpc_sim_bridge.goal_publisher_node import SIM_GOAL_POSES

from ros_probe import Probe, isolated_test_env

pytestmark = pytest.mark.graph
# the planner's background compile is test_full_graph's subject; here it would only take CPU.
# Two push subscribers (the bridge's finger and the probe): the episode starts once the probe
# has matched the planner, so it sees every status (discovery takes seconds on a loaded machine)
EAGER = {"compile": False, "push_subscribers": 2}


def _state(status) -> str:
    return {kv.key: kv.value for kv in status.values}.get("state", "")


def _watch(probe):
    probe.watch_all(
        [
            (PoseArray, topics.SIM_OBJECT_POSES, qos.RELIABLE_QOS),
            (PoseArray, topics.PUSH, qos.RELIABLE_QOS),
            (PoseArray, SIM_GOAL_POSES, qos.LATCHED_QOS),
            (DiagnosticStatus, topics.PLANNER_STATUS, qos.RELIABLE_QOS),
            (DiagnosticStatus, topics.PERCEPTION_STATUS, qos.RELIABLE_QOS),
        ]
    )


def test_the_graph_reaches_the_goal_at_the_kinect_sd_resolution(tmp_path, cell):
    """512x424 (Kinect V2 sd) with noise: the ground truth reaches the goal via the model view."""
    graph = demo_graph(seed=3, n_objects=1, goal_distance_m=0.06, max_steps=15, robot="finger",
                       planner=EAGER)
    for spec in graph:
        if spec.executable in ("sim_bridge", "goal_publisher"):
            spec.parameters["camera"] = "kinect2_sd"
    with ProcessGraph(tmp_path, isolated_test_env()) as g:
        g.start_all(graph)
        probe = Probe(g.domain_id)
        try:
            _watch(probe)
            probe.spin_until(lambda: SIM_GOAL_POSES in probe.latest, 60, "the goal")
            goal, _ = msg_to_poses(probe.latest[SIM_GOAL_POSES])
            cell.reset(seed=3, n_objects=1)
            before = np.linalg.norm(cell.poses()[:, :2] - goal[:, :2], axis=1)
            status = lambda: probe.latest.get(topics.PLANNER_STATUS)  # noqa: E731
            try:
                probe.spin_until(
                    lambda: status() is not None and _state(status()) in ("done", "failed"),
                    240,
                    "the planner to finish",
                )
            except AssertionError as exc:
                tails = "\n".join(f"--- {n}\n{g.log(n)[-2000:]}" for n in g.procs)
                raise AssertionError(f"{exc}\n{tails}") from None
            probe.spin(1.0)
            end, _ = msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])
            after = np.linalg.norm(end[:, :2] - goal[:, :2], axis=1)
            print(f"sd: distance {before.round(3)} -> {after.round(3)} m, {_state(status())}")
            assert after.max() < 0.03 and after.max() < before.max() - 0.02, (before, after)
        finally:
            probe.close()
        codes = g.stop_all()
    assert all(c == 0 for c in codes.values()), codes


def test_a_belief_the_camera_contradicts_never_ends_as_done(tmp_path):
    """The executor answers 'done' but moves nothing, and the tracker has no correction: the
    estimate (pure prediction) walks to the goal, the detections stay put. The planner must not
    declare done, and says why."""
    graph = demo_graph(
        seed=3,
        n_objects=1,
        goal_distance_m=0.05,
        max_steps=15,
        tracker={"correction_model": ""},
        # the open-loop estimate reaches 2 cm sooner than 1 cm
        planner={"success_m": 0.02, **EAGER},
        robot="finger",  # the finger bridge's fault_ignore_pushes: a lying executor
    )
    graph[0].parameters["fault_ignore_pushes"] = True
    with ProcessGraph(tmp_path, isolated_test_env()) as g:
        g.start_all(graph)
        probe = Probe(g.domain_id)
        try:
            _watch(probe)
            status = lambda: probe.latest.get(topics.PLANNER_STATUS)  # noqa: E731
            probe.spin_until(
                lambda: status() is not None and _state(status()) in ("done", "failed"),
                240,
                "the planner to finish",
            )
            states = [_state(s) for s in probe.history[topics.PLANNER_STATUS]]
            messages = [s.message for s in probe.history[topics.PLANNER_STATUS]]
            vetoed = [m for m in messages if "detection is" in m and "not done" in m]
            print("\n".join(messages[-4:]))
            assert "done" not in states and states[-1] == "failed", states
            assert vetoed, messages
            tracker = [s.message for s in probe.history.get(topics.PERCEPTION_STATUS, [])]
            assert any("estimate and detections disagree" in m for m in tracker), tracker
        finally:
            probe.close()
        codes = g.stop_all()
    assert all(c == 0 for c in codes.values()), codes


def test_camera_frames_of_the_wrong_size_are_answered_and_the_nodes_keep_serving(tmp_path):
    """A depth frame of another size, and a goal image of another aspect ratio than the camera."""
    graph = demo_graph(seed=3, n_objects=2, robot="finger")[:2]  # sim_bridge (qhd) + segmentation
    graph[1].parameters["method"] = "depth"
    with ProcessGraph(tmp_path, isolated_test_env()) as g:
        g.start_all(graph)
        probe = Probe(g.domain_id)
        try:
            probe.watch_all(
                [
                    (DiagnosticStatus, topics.PERCEPTION_STATUS, qos.RELIABLE_QOS),
                    (PoseArray, topics.DETECTED_OBJECTS, qos.RELIABLE_QOS),
                    (Image, topics.COLOR_IMAGE, qos.SENSOR_QOS),
                    (Image, topics.VIEW_IMAGE, qos.SENSOR_QOS),
                    (CameraInfo, topics.VIEW_INFO, qos.SENSOR_QOS),
                    (CameraInfo, topics.COLOR_INFO, qos.SENSOR_QOS),
                    (TFMessage, topics.TF_STATIC, qos.TF_STATIC_QOS),
                ]
            )
            probe.spin_until(lambda: topics.DETECTED_OBJECTS in probe.latest, 60, "detections")
            # segmentation publishes each frame's model view: 128 px, same stamp, the view camera
            # (the probe joins mid-stream: wait for a view of a colour frame it received too)
            def matched_views():
                h = probe.history
                colour = {stamp_key(m.header.stamp) for m in h.get(topics.COLOR_IMAGE, [])}
                views = h.get(topics.VIEW_IMAGE, [])
                return [v for v in views if stamp_key(v.header.stamp) in colour]

            needed = {topics.VIEW_INFO, topics.COLOR_INFO, topics.TF_STATIC}
            ready = lambda: matched_views() and needed <= set(probe.latest)  # noqa: E731
            probe.spin_until(ready, 20, "a view with a colour frame's stamp")
            view, view_info = matched_views()[-1], probe.latest[topics.VIEW_INFO]
            assert (view.width, view.height) == (MODEL_SIZE, MODEL_SIZE)
            latest = probe.latest
            tree = add_tf_message(StaticTransforms(), latest[topics.TF_STATIC])
            camera = CameraModel.from_camera_info(
                latest[topics.COLOR_INFO], tree.lookup(topics.BASE_FRAME, topics.CAMERA_FRAME))
            expected = ModelView.for_camera(camera).view_camera
            np.testing.assert_allclose(np.reshape(view_info.k, (3, 3)), expected.K, atol=1e-9)
            colour = probe.latest[topics.COLOR_IMAGE]
            pub_depth = probe.node.create_publisher(Image, topics.DEPTH_IMAGE, qos.SENSOR_QOS)
            pub_goal = probe.node.create_publisher(Image, topics.GOAL_IMAGE, qos.RELIABLE_QOS)
            small = np.full(
                (120, 160), 650, np.uint16
            )  # 16UC1 at 160x120 against a 960x540 colour
            messages = lambda: [s.message for s in probe.history.get(topics.PERCEPTION_STATUS, [])]  # noqa: E731
            pub_colour = probe.node.create_publisher(Image, topics.COLOR_IMAGE, qos.SENSOR_QOS)
            for _ in range(20):  # a colour frame and a depth frame of another size, same stamp
                colour.header.stamp = probe.node.get_clock().now().to_msg()
                pub_colour.publish(colour)
                pub_depth.publish(image_codec.encode(small, "16UC1", colour.header))
                probe.spin(0.1)
                if any("does not match colour" in m for m in messages()):
                    break
            assert any("does not match colour" in m for m in messages()), messages()
            pub_goal.publish(image_codec.encode(np.zeros((480, 640, 3), np.uint8), "rgb8"))
            probe.spin_until(
                lambda: any("another aspect ratio" in m for m in messages()),
                20,
                "the goal refusal",
            )
            n = len(probe.history[topics.DETECTED_OBJECTS])
            probe.spin_until(
                lambda: len(probe.history[topics.DETECTED_OBJECTS]) > n + 2,
                20,
                "detections after the bad input",
            )
        finally:
            probe.close()
        codes = g.stop_all()
    assert all(c == 0 for c in codes.values()), codes
