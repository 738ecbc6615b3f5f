"""The segmentation node with the sim bridge, as real processes over DDS: detections and goal
objects.
"""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from ocmpc_bringup.process_graph import ProcessGraph
from ocmpc_core import image_codec, qos, topics
from ocmpc_core.pose_messages import msg_to_poses

from ros_probe import FAST_CAMERA, Probe, isolated_test_env

pytestmark = [pytest.mark.graph, pytest.mark.xdist_group("segmentation_graph")]  # one graph
SEED = 7


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    env = isolated_test_env()
    g = ProcessGraph(tmp_path_factory.mktemp("segmentation_logs"), env)
    g.start(
        "sim_bridge",
        "ocmpc_sim_bridge",
        "sim_bridge",
        ros_args=FAST_CAMERA
        + ["-p", f"seed:={SEED}", "-p", "n_objects:=3", "-p", "publish_rate_hz:=5.0"],
    )
    g.start("segmentation", "ocmpc_perception", "segmentation", ros_args=["-p", "method:=depth"])
    probe = Probe(g.domain_id)
    probe.watch_all(
        [
            (PoseArray, topics.DETECTED_OBJECTS, qos.RELIABLE_QOS),
            (PoseArray, topics.GOAL_OBJECTS, qos.LATCHED_QOS),
            (PoseArray, topics.SIM_OBJECT_POSES, qos.RELIABLE_QOS),
            (DiagnosticStatus, topics.PERCEPTION_STATUS, qos.RELIABLE_QOS),
            (Image, topics.GOAL_MATCH_IMAGE, qos.LATCHED_QOS),
        ]
    )
    probe.goal_pub = probe.node.create_publisher(Image, topics.GOAL_IMAGE, qos.RELIABLE_QOS)
    try:
        probe.spin_until(
            lambda: (
                topics.DETECTED_OBJECTS in probe.latest and topics.SIM_OBJECT_POSES in probe.latest
            ),
            60,
            "detections:\n" + g.log("segmentation"),
        )
        probe.spin_until(
            lambda: probe.goal_pub.get_subscription_count() > 0,
            20,
            "segmentation to subscribe goals",
        )
        yield g, probe
    finally:
        probe.close()
        codes = g.stop_all()
        assert codes == {"sim_bridge": 0, "segmentation": 0}, f"{codes}\n{g.log('segmentation')}"


def test_image_in_detections_out(graph):
    _, probe = graph
    detected, _ = msg_to_poses(probe.latest[topics.DETECTED_OBJECTS])
    truth, _ = msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])
    assert len(detected) == len(truth) == 3
    errors = [min(np.linalg.norm(d[:2] - t[:2]) for d in detected) for t in truth]
    assert max(errors) < 0.01, f"detection errors {errors} m"


def test_goal_image_in_goal_objects_out_in_the_current_order(graph, cell):
    _, probe = graph
    detected, _ = msg_to_poses(probe.latest[topics.DETECTED_OBJECTS])
    truth, _ = msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])
    cell.reset(seed=SEED, n_objects=3)  # the bridge's first scene, reproduced in this process
    np.testing.assert_allclose(cell.poses()[:, :2], truth[:, :2], atol=1e-6)
    goal_poses = cell.poses()
    goal_poses[:, :2] = goal_poses[
        [2, 0, 1], :2
    ]  # a permutation: each object goes where another one was
    goal_poses[:, 2] += 0.7
    probe.goal_pub.publish(
        image_codec.encode(
            cell.goal_image(goal_poses), "rgb8", Header(frame_id=topics.CAMERA_FRAME)
        )
    )
    probe.spin_until(lambda: topics.GOAL_OBJECTS in probe.latest, 20, "goal objects")
    goal, _ = msg_to_poses(probe.latest[topics.GOAL_OBJECTS])
    for i, d in enumerate(detected):
        k = int(
            np.argmin(np.linalg.norm(truth[:, :2] - d[:2], axis=1))
        )  # detected id i is sim object k
        assert np.linalg.norm(goal[i, :2] - goal_poses[k, :2]) < 0.015, (
            f"goal of object {i} is {goal[i]}"
        )
    # the match is drawn for the user: the view, 4x, with a circle per object and its arrow
    picture = image_codec.decode_rgb(probe.spin_until(
        lambda: probe.latest.get(topics.GOAL_MATCH_IMAGE), 10, "the goal match picture"))
    assert picture.shape == (512, 512, 3)
    drawn = (picture == (0, 190, 0)).all(-1)  # the "matched" colour, exactly (not antialiased)
    assert drawn.sum() > 300, "no object, goal and arrow drawn as matched"


def test_goal_with_the_wrong_object_count_is_refused(graph, cell):
    _, probe = graph
    n = len(probe.history.get(topics.PERCEPTION_STATUS, []))
    cell.reset(seed=SEED + 1, n_objects=1)
    probe.goal_pub.publish(image_codec.encode(cell.goal_image(cell.poses()), "rgb8", Header()))
    status = probe.spin_until(
        lambda: next(
            (
                s
                for s in probe.history.get(topics.PERCEPTION_STATUS, [])[n:]
                if "goal refused" in s.message
            ),
            None,
        ),
        20,
        "a goal refusal",
    )
    assert status.level == DiagnosticStatus.ERROR and (
        "the goal shows 1 object(s), the table 3" in status.message
    ), status.message
    # which: the two objects the goal photo misses, by id, colour and place
    assert status.message.count("has no goal object") == 2, status.message
