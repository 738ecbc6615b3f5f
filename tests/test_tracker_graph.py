"""sim_bridge + segmentation + tracker as real processes: identities and centres follow a push."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from std_msgs.msg import Header

from ocmpc_bringup.process_graph import ProcessGraph
from ocmpc_core import qos, topics
from ocmpc_core.pose_messages import msg_to_poses, push_to_msg
from ocmpc_core.push_answer import PushAnswer
from ocmpc_core.stamps import seconds

from ros_probe import Probe, isolated_test_env

pytestmark = pytest.mark.graph


def test_tracked_objects_follow_pushes_with_their_identities(tmp_path):
    env = isolated_test_env()
    with ProcessGraph(tmp_path, env) as g:
        g.start(
            "sim_bridge",
            "ocmpc_sim_bridge",
            "sim_bridge",
            ros_args=["-p", "seed:=2", "-p", "publish_rate_hz:=5.0"],
        )
        g.start(
            "segmentation", "ocmpc_perception", "segmentation", ros_args=["-p", "method:=depth"]
        )
        g.start(
            "tracker", "ocmpc_perception", "tracker", ros_args=["-p", "associate:=true"]
        )  # no predictions here
        probe = Probe(g.domain_id)
        try:
            probe.watch_all(
                [
                    (PoseArray, topics.TRACKED_OBJECTS, qos.RELIABLE_QOS),
                    (PoseArray, topics.SIM_OBJECT_POSES, qos.RELIABLE_QOS),
                    (DiagnosticStatus, topics.PUSH_STATUS, qos.RELIABLE_QOS),
                ]
            )
            push_pub = probe.node.create_publisher(PoseArray, topics.PUSH, qos.RELIABLE_QOS)
            probe.spin_until(
                lambda: {topics.TRACKED_OBJECTS, topics.SIM_OBJECT_POSES} <= set(probe.latest),
                60,
                "tracked objects:\n" + g.log("tracker") + g.log("segmentation"),
            )
            probe.spin_until(lambda: push_pub.get_subscription_count() > 0, 20, "the bridge")
            tracked, _ = msg_to_poses(probe.latest[topics.TRACKED_OBJECTS])
            truth, _ = msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])
            identity = [
                int(np.argmin(np.linalg.norm(truth[:, :2] - p[:2], axis=1))) for p in tracked
            ]
            assert sorted(identity) == list(range(len(truth)))
            for _ in range(4):
                k = 0
                direction = np.array([0.65, 0.0]) - truth[k, :2]
                direction /= np.linalg.norm(direction)
                start = truth[k, :2] - 0.065 * direction
                n = len(probe.history.get(topics.PUSH_STATUS, []))
                push_pub.publish(
                    push_to_msg(start, start + 0.05 * direction, 0.0, Header(frame_id="base"))
                )
                status = probe.spin_until(
                    lambda: (
                        len(probe.history.get(topics.PUSH_STATUS, [])) > n
                        and probe.history[topics.PUSH_STATUS][n]
                    ),
                    20,
                    "push status",
                )
                frame_t = PushAnswer.from_status(status).frame_s
                probe.spin_until(
                    lambda: (
                        seconds(probe.latest[topics.TRACKED_OBJECTS].header.stamp)
                        >= frame_t - 1e-6
                    ),
                    20,
                    "a tracked update after the push",
                )
                probe.spin_until(
                    lambda: (
                        seconds(probe.latest[topics.SIM_OBJECT_POSES].header.stamp)
                        >= frame_t - 1e-6
                    ),
                    20,
                    "ground truth after the push",
                )
                tracked, _ = msg_to_poses(probe.latest[topics.TRACKED_OBJECTS])
                truth, _ = msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])
                errors = [
                    np.linalg.norm(tracked[i, :2] - truth[identity[i], :2])
                    for i in range(len(tracked))
                ]
                assert max(errors) < 0.01, (
                    f"tracking errors {errors} m; tracked {tracked.tolist()} truth "
                    f"{truth.tolist()} identity {identity}\n" + g.log("tracker")
                )
        finally:
            probe.close()
        codes = g.stop_all()
    assert codes == {"sim_bridge": 0, "segmentation": 0, "tracker": 0}
