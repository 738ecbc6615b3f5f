"""The sim bridge as a real process over real DDS, in an isolated ROS domain.

Publishes pushes like a planner would and checks the camera stream answers them.
"""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Pose, PoseArray
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage

from ocmpc_bringup.process_graph import ProcessGraph, isolated_ros_env
from ocmpc_core import image_codec, qos, topics
from ocmpc_core.camera_model import CameraModel
from ocmpc_core.pose_messages import add_tf_message, msg_to_poses, poses_to_msg, push_to_msg
from ocmpc_core.push_answer import PushAnswer
from ocmpc_core.stamps import seconds
from ocmpc_core.static_transforms import StaticTransforms

from ros_probe import FAST_CAMERA, Probe, isolated_test_env

pytestmark = [pytest.mark.graph, pytest.mark.xdist_group("sim_bridge_graph")]  # one graph


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    env = isolated_test_env()
    g = ProcessGraph(tmp_path_factory.mktemp("sim_bridge_logs"), env)
    g.start(
        "sim_bridge",
        "ocmpc_sim_bridge",
        "sim_bridge",
        ros_args=FAST_CAMERA + ["-p", "seed:=4", "-p", "publish_rate_hz:=5.0"],
    )
    probe = Probe(g.domain_id)
    probe.watch_all(
        [
            (Image, topics.COLOR_IMAGE, qos.SENSOR_QOS),
            (Image, topics.DEPTH_IMAGE, qos.SENSOR_QOS),
            (CameraInfo, topics.COLOR_INFO, qos.SENSOR_QOS),
            (TFMessage, topics.TF_STATIC, qos.TF_STATIC_QOS),
            (PoseArray, topics.SIM_OBJECT_POSES, qos.RELIABLE_QOS),
            (DiagnosticStatus, topics.PUSH_STATUS, qos.RELIABLE_QOS),
        ]
    )
    probe.push_pub = probe.node.create_publisher(PoseArray, topics.PUSH, qos.RELIABLE_QOS)
    try:
        probe.spin_until(
            lambda: all(
                t in probe.latest
                for t in (
                    topics.COLOR_IMAGE,
                    topics.DEPTH_IMAGE,
                    topics.COLOR_INFO,
                    topics.TF_STATIC,
                    topics.SIM_OBJECT_POSES,
                )
            ),
            60,
            "the first frame from sim_bridge:\n" + g.log("sim_bridge"),
        )
        probe.spin_until(
            lambda: probe.push_pub.get_subscription_count() > 0,
            20,
            "sim_bridge to subscribe /ocmpc/push",
        )
        yield g, probe
    finally:
        probe.close()
        codes = g.stop_all()
        assert codes["sim_bridge"] == 0, (
            f"sim_bridge did not exit cleanly ({codes}):\n{g.log('sim_bridge')}"
        )


def _send_push(probe, start, end) -> DiagnosticStatus:
    n = len(probe.history.get(topics.PUSH_STATUS, []))
    probe.push_pub.publish(
        push_to_msg(
            start,
            end,
            0.0,
            Header(frame_id=topics.BASE_FRAME, stamp=probe.node.get_clock().now().to_msg()),
        )
    )
    probe.spin_until(
        lambda: len(probe.history.get(topics.PUSH_STATUS, [])) > n, 20, "a push status"
    )
    return probe.history[topics.PUSH_STATUS][n]


def _frame_after(probe, stamp_s: float) -> Image:
    return probe.spin_until(
        lambda: (
            (m := probe.latest[topics.COLOR_IMAGE])
            and seconds(m.header.stamp) >= stamp_s - 1e-6
            and m
        ),
        20,
        "a frame after the push",
    )


def test_this_modules_tests_share_one_worker_and_its_graph(request):
    """Under `make test` (xdist --dist loadgroup) the module's xdist_group holds: every test here
    runs on one worker, so the module's graph starts once (pytest 9.2 broke it silently)."""
    if request.config.getoption("dist", "no") == "loadgroup":
        assert request.node.nodeid.endswith("@sim_bridge_graph"), request.node.nodeid


def test_camera_topics_are_consistent(graph):
    _, probe = graph
    rgb, depth, info = (
        probe.latest[t] for t in (topics.COLOR_IMAGE, topics.DEPTH_IMAGE, topics.COLOR_INFO)
    )
    assert (rgb.encoding, depth.encoding) == ("rgb8", "16UC1")  # as the Kinect V2 drivers
    assert (
        rgb.header.frame_id == depth.header.frame_id == info.header.frame_id == topics.CAMERA_FRAME
    )
    assert (info.width, info.height) == (rgb.width, rgb.height) == (depth.width, depth.height)
    tf = probe.latest[topics.TF_STATIC]
    frames = [(t.header.frame_id, t.child_frame_id) for t in tf.transforms]
    assert frames == [(topics.BASE_FRAME, topics.CAMERA_LINK_FRAME),
                      (topics.CAMERA_LINK_FRAME, topics.CAMERA_FRAME)]
    d = image_codec.decode_depth_m(depth)
    assert 0.4 < np.nanmin(d) < np.nanmax(d) < 0.7  # metres: objects above a table 0.6 m below


def test_a_push_changes_the_image_where_the_object_was(graph):
    _, probe = graph
    tree = add_tf_message(StaticTransforms(), probe.latest[topics.TF_STATIC])
    cam = CameraModel.from_camera_info(probe.latest[topics.COLOR_INFO],
                                       tree.lookup(topics.BASE_FRAME, topics.CAMERA_FRAME))
    before = image_codec.decode_rgb(probe.latest[topics.COLOR_IMAGE]).astype(int)
    xyz, _ = msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])
    target = xyz[0]
    direction = np.array([0.65, 0.0]) - target[:2]
    direction /= np.linalg.norm(direction)
    start = target[:2] - 0.065 * direction
    status = _send_push(probe, start, start + 0.05 * direction)
    assert status.level == DiagnosticStatus.OK and status.message == "done", status.message
    frame_stamp = PushAnswer.from_status(status).frame_s
    after = image_codec.decode_rgb(_frame_after(probe, frame_stamp)).astype(int)
    u, v = np.rint(cam.project(target)[0]).astype(int)
    r = 6
    changed = np.abs(after - before)[v - r : v + r, u - r : u + r].mean()
    assert changed > 10, f"object region barely changed (mean abs diff {changed:.1f})"
    others = [np.rint(cam.project(x)[0]).astype(int) for x in xyz[1:]]
    far = [
        (uu, vv)
        for uu in range(8, 120, 16)
        for vv in range(8, 120, 16)
        if all(np.hypot(uu - ou, vv - ov) > 30 for ou, ov in [(u, v), *others])
    ]
    assert far and all(
        np.abs(after - before)[vv - 3 : vv + 3, uu - 3 : uu + 3].max() == 0 for uu, vv in far
    )


def test_bad_pushes_are_answered_and_the_node_keeps_serving(graph):
    _, probe = graph
    status = _send_push(probe, [0.1, 0.0], [0.12, 0.0])
    assert status.level == DiagnosticStatus.ERROR and "outside the workspace" in status.message
    status = _send_push(probe, [0.6, 0.0], [0.7, 0.0])
    assert status.level == DiagnosticStatus.ERROR and "exceeds the maximum" in status.message
    before = msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])[0]
    status = _send_push(probe, [float("nan"), 0.0], [0.6, 0.0])
    assert status.level == DiagnosticStatus.ERROR and "not finite" in status.message, (
        status.message
    )
    np.testing.assert_array_equal(
        msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])[0], before
    )  # nothing moved
    n = len(probe.history[topics.PUSH_STATUS])
    probe.push_pub.publish(PoseArray(header=Header(frame_id="base"), poses=[Pose()] * 3))
    probe.spin_until(
        lambda: len(probe.history[topics.PUSH_STATUS]) > n, 20, "an answer to a 3-pose push"
    )
    assert "exactly 2 poses" in probe.history[topics.PUSH_STATUS][n].message
    status = _send_push(probe, [0.45, -0.2], [0.47, -0.2])  # empty corner: a valid, harmless push
    assert status.level == DiagnosticStatus.OK


def test_a_push_into_a_keep_out_object_is_refused_with_its_reason(graph):
    _, probe = graph
    zones_pub = probe.node.create_publisher(PoseArray, topics.KEEP_OUT, qos.LATCHED_QOS)
    xyz, _ = msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])
    header = Header(frame_id=topics.BASE_FRAME)
    zones_pub.publish(poses_to_msg(xyz[1:2], None, header))  # object 1 must not be touched
    try:
        probe.spin_until(lambda: zones_pub.get_subscription_count() > 0, 20,
                         "sim_bridge to subscribe /ocmpc/keep_out")
        past = xyz[1, :2] + [0.0, 0.06]  # a stroke 6 cm beside it: inside the 7 cm radius

        def refused():  # until the zones arrive the push is executed (and may nudge the scene)
            before = msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])[0]
            s = _send_push(probe, past - [0.02, 0.0], past + [0.02, 0.0])
            return (s, before) if s.level == DiagnosticStatus.ERROR else None

        status, before = probe.spin_until(refused, 20, "the zones to arrive and the push refused")
        assert "rejected: push passes 0.060 m from keep-out zone 0 of /ocmpc/keep_out" \
            in status.message, \
            status.message
        assert "it must keep 0.070 m" in status.message
        n = len(probe.history[topics.SIM_OBJECT_POSES])
        probe.spin_until(lambda: len(probe.history[topics.SIM_OBJECT_POSES]) > n, 10,
                         "the poses after the refusal")
        np.testing.assert_array_equal(msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])[0],
                                      before)  # the refused push moved nothing
        status = _send_push(probe, [0.45, -0.2], [0.47, -0.2])  # far from it: done
        assert status.level == DiagnosticStatus.OK, status.message
    finally:
        zones_pub.publish(PoseArray(header=header))  # no keep-out objects for the other tests
        probe.spin_until(lambda: _send_push(probe, [0.45, -0.2], [0.47, -0.2]).level
                         == DiagnosticStatus.OK, 20, "the zones cleared")
        probe.node.destroy_publisher(zones_pub)


def test_reset_service_draws_a_new_scene(graph):
    _, probe = graph
    client = probe.node.create_client(Trigger, topics.SIM_RESET)
    probe.spin_until(lambda: client.service_is_ready(), 20, "/sim/reset")
    before, _ = msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])
    future = client.call_async(Trigger.Request())
    probe.spin_until(lambda: future.done(), 20, "the reset answer")
    assert future.result().success, future.result().message
    probe.spin_until(
        lambda: not np.allclose(msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])[0], before),
        20,
        "new object poses after reset",
    )


@pytest.mark.parametrize(
    "override, reason",
    [
        ("n_objects:=9", "n_objects out of range"),
        ("shapes:=sphere", "unknown shapes ['sphere']"),
        ("camera:=kinect1", "parameter 'camera' must be one of model, kinect2_hd"),
        ("noise:=webcam", "parameter 'noise' must be one of none, kinect2"),
        ("depth_encoding:=8UC1", "parameter 'depth_encoding' must be one of"),
        ("image_width:=8", "image_width must be 0 (the preset's) or at least 16"),
    ],
)
def test_bad_parameters_fail_at_start_with_a_clear_message(tmp_path, override, reason):
    with ProcessGraph(tmp_path, isolated_ros_env()) as g:
        g.start("sim_bridge", "ocmpc_sim_bridge", "sim_bridge", ros_args=["-p", override])
        assert g.wait("sim_bridge", 30) == 2
        assert reason in g.log("sim_bridge") and "Traceback" not in g.log("sim_bridge")
