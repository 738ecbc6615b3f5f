"""A goal saved from the camera and replayed, as a user does it on the cell: `goal_image capture`,
scramble the table, `goal_image publish`, the episode reaches the saved arrangement (ground
truth). A goal file that misses an object, or has one too many, is refused naming it, and
nothing moves. Real
processes over DDS."""

import subprocess

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger

from ocmpc_bringup.goal_file import GoalImage, load_goal, save_goal
from ocmpc_bringup.process_graph import ProcessGraph, resolve_executable
from ocmpc_core import qos, topics
from ocmpc_core.pose_messages import msg_to_poses

from ros_probe import FAST_CAMERA, Probe, isolated_test_env

pytestmark = pytest.mark.graph
# scene 2 -> the reset's scene 3 moves the two objects 8 and 6 cm: an episode of a few pushes
SEED = 2


def goal_image(env: dict, *args: str, timeout_s: float = 60) -> subprocess.CompletedProcess:
    exe = resolve_executable("ocmpc_bringup", "goal_image")
    return subprocess.run([str(exe), *args], env=env, capture_output=True, text=True,
                          timeout=timeout_s)


def test_a_captured_goal_is_reached_after_the_table_is_scrambled(tmp_path, cell):
    env = isolated_test_env()
    with ProcessGraph(tmp_path / "logs", env) as g:
        g.start("sim_bridge", "ocmpc_sim_bridge", "sim_bridge", ros_args=FAST_CAMERA + [
            "-p", f"seed:={SEED}", "-p", "n_objects:=2", "-p", "robot:=finger"])
        probe = Probe(g.domain_id)
        logs = lambda: "\n".join(f"--- {n}\n{g.log(n)[-1500:]}" for n in g.procs)  # noqa: E731
        try:
            probe.watch_all([
                (PoseArray, topics.SIM_OBJECT_POSES, qos.RELIABLE_QOS),
                (PoseArray, topics.PUSH, qos.RELIABLE_QOS),
                (DiagnosticStatus, topics.PERCEPTION_STATUS, qos.RELIABLE_QOS),
                (DiagnosticStatus, topics.PLANNER_STATUS, qos.RELIABLE_QOS),
                (Image, topics.GOAL_MATCH_IMAGE, qos.LATCHED_QOS),
                (Image, topics.GOAL_IMAGE, qos.LATCHED_QOS),
            ])
            probe.spin_until(lambda: topics.SIM_OBJECT_POSES in probe.latest, 60, "the bridge")

            # 1. the user arranged the table (the bridge's first scene) and captures it
            png = tmp_path / "goal.png"
            run = goal_image(env, "capture", "--out", str(png), "--timeout", "30")
            assert run.returncode == 0, run.stderr + logs()
            assert "2 object(s) in the table square" in run.stdout, run.stdout
            saved = load_goal(png)
            cell.reset(seed=SEED, n_objects=2)  # the bridge's first scene, reproduced here
            np.testing.assert_allclose(saved.true_poses[:, :2], cell.poses()[:, :2], atol=1e-4)
            assert saved.camera is not None and saved.rgb.shape == (128, 128, 3)
            # a goal photo that misses object 1 (off the table), before the table is scrambled
            hidden = cell.poses()
            hidden[1, :2] = (3.0, 3.0)
            save_goal(GoalImage(cell.goal_image(hidden), tmp_path / "missing.png"))
            # and one with an extra object: the same scene drawn with three (the first two alike)
            cell.reset(seed=SEED, n_objects=3)
            save_goal(GoalImage(cell.render().rgb, tmp_path / "extra.png"))
            # and one of another aspect ratio: refused naming the file, before anything starts
            save_goal(GoalImage(np.zeros((64, 128, 3), np.uint8), tmp_path / "wide.png"))
            run = goal_image(env, "publish", str(tmp_path / "wide.png"), timeout_s=60)
            assert run.returncode == 2 and "wide.png: refused" in run.stderr, run.stderr
            assert "another aspect ratio" in run.stderr, run.stderr

            # 2. scramble: the bridge's next scene
            reply = probe.call(Trigger, topics.SIM_RESET, Trigger.Request())
            assert reply.success, reply.message
            probe.spin(1.0)
            scrambled = msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])[0]
            before = np.linalg.norm(scrambled[:, :2] - saved.true_poses[:, :2], axis=1)
            assert before.min() > 0.05, before
            g.start("segmentation", "ocmpc_perception", "segmentation")
            g.start("tracker", "ocmpc_perception", "tracker")
            g.start("planner", "ocmpc_planner", "planner", ros_args=[
                "-p", "push_subscribers:=2", "-p", "compile:=false", "-p", "max_steps:=25"])

            # segmentation's status is one-shot: this probe must have matched it before a goal
            probe.spin_until(lambda: probe.matched(topics.PERCEPTION_STATUS), 60,
                             "segmentation's status publisher")

            # 3. the goal that misses an object: refused, naming it; nothing moves
            g.start("goal_missing", "ocmpc_bringup", "goal_image",
                    args=["publish", str(tmp_path / "missing.png")])
            refusal = probe.spin_until(lambda: next(
                (s for s in probe.history.get(topics.PERCEPTION_STATUS, [])
                 if "goal refused" in s.message), None), 60, "a goal refusal\n" + logs())
            assert refusal.level == DiagnosticStatus.ERROR, refusal.message
            assert "the goal shows 1 object(s), the table 2" in refusal.message
            assert refusal.message.count("has no goal object") == 1, refusal.message
            picture = probe.spin_until(lambda: probe.latest.get(topics.GOAL_MATCH_IMAGE), 10,
                                       "the match picture of the refused goal")
            assert (picture.width, picture.height) == (512, 512)
            assert g.stop("goal_missing") == 0
            g.start("goal_extra", "ocmpc_bringup", "goal_image",
                    args=["publish", str(tmp_path / "extra.png")])
            refusal = probe.spin_until(lambda: next(
                (s for s in probe.history.get(topics.PERCEPTION_STATUS, [])
                 if "matches no object on the table" in s.message), None), 60,
                "the refusal of a goal with an extra object")
            assert "the goal shows 3 object(s), the table 2" in refusal.message, refusal.message
            probe.spin(3.0)
            assert topics.PUSH not in probe.latest, "a push followed a refused goal"
            still = msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])[0]
            np.testing.assert_allclose(still, scrambled, atol=1e-6)
            assert g.stop("goal_extra") == 0

            # 4. the captured goal: the episode reaches it
            g.start("goal_image", "ocmpc_bringup", "goal_image", args=["publish", str(png)])

            def finished():
                s = probe.latest.get(topics.PLANNER_STATUS)
                return s is not None and {kv.key: kv.value for kv in s.values}.get(
                    "state") in ("done", "failed")

            probe.spin_until(finished, 240, "the planner to finish\n" + logs())
            probe.spin(1.0)  # the last push's outcome
            end = msg_to_poses(probe.latest[topics.SIM_OBJECT_POSES])[0]
            after = np.linalg.norm(end[:, :2] - saved.true_poses[:, :2], axis=1)
            pushes = len(probe.history.get(topics.PUSH, []))
            print(f"distance to the captured goal per object {before.round(3)} -> "
                  f"{after.round(3)} m in {pushes} pushes")
            assert after.max() < 0.02, f"{before} -> {after} m in {pushes} pushes\n{logs()}"
            assert "published latched" in g.log("goal_image"), g.log("goal_image")
            # re-published on request, with a new stamp: a new goal for every consumer
            first = probe.latest[topics.GOAL_IMAGE].header.stamp
            reply = probe.call(Trigger, topics.GOAL_IMAGE_REPUBLISH, Trigger.Request())
            assert reply.success and "published again" in reply.message, reply.message
            again = probe.spin_until(lambda: (m := probe.latest[topics.GOAL_IMAGE]).header.stamp
                                     != first and m, 10, "the re-published goal")
            assert (again.width, again.height) == (128, 128)
        finally:
            probe.close()


def test_capture_without_a_camera_saves_nothing_and_says_what_is_missing(tmp_path):
    from ocmpc_bringup.process_graph import release_ros_domain

    env = isolated_test_env()  # a domain of its own: no camera in it
    try:
        run = goal_image(env, "capture", "--out", str(tmp_path / "goal.png"), "--timeout", "2")
    finally:
        release_ros_domain(int(env["ROS_DOMAIN_ID"]))
    assert run.returncode == 1, run.stdout + run.stderr
    for missing in (topics.COLOR_IMAGE, topics.COLOR_INFO, topics.TF_STATIC):
        assert missing in run.stderr and "nothing saved" in run.stderr, run.stderr
    assert not (tmp_path / "goal.png").exists() and not (tmp_path / "goal.yaml").exists()
