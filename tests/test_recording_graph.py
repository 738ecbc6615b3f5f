"""Recording through the graph (real processes, DDS): a demo episode to a rosbag2 MCAP bag and back
through segmentation + tracker; random pushes into dataset shards, with the recorder killed
mid-video and restarted."""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from rclpy.serialization import deserialize_message

from ocmpc_bringup.demo_graph import demo_graph, recording_graph
from ocmpc_bringup.process_graph import ProcessGraph, resolve_executable, wait_until
from ocmpc_core import qos, topics
from ocmpc_core.model_view import MODEL_SIZE, ROI_SIDE_M
from ocmpc_core.pose_messages import msg_to_poses
from ocmpc_core.push_dataset import complete_shards, open_shard
from ocmpc_core.stamps import stamp_key
from ocmpc_core.transition_data import TransitionData
from ocmpc_recording.episode_bag import bag_messages

from ros_probe import Probe, isolated_test_env

pytestmark = pytest.mark.graph
FAST = ["--camera", "model", "--noise", "none", "--robot", "finger", "--no-compile"]
# what segmentation and the tracker publish: left out of the replay, computed afresh
REDONE = [topics.DETECTED_OBJECTS, topics.GOAL_OBJECTS, topics.VIEW_IMAGE, topics.VIEW_INFO,
          topics.GOAL_VIEW_IMAGE, topics.PERCEPTION_STATUS, topics.TRACKED_OBJECTS]


def _mcap_counts(bag: Path) -> dict[str, int]:
    """Messages per topic, read with the MCAP library itself (not the writer's)."""
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    (mcap,) = bag.glob("*.mcap")
    with open(mcap, "rb") as f:
        for _, channel, _ in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def _tracked_by_stamp(messages) -> dict[tuple[int, int], np.ndarray]:
    return {stamp_key(m.header.stamp): msg_to_poses(m)[0][:, :2] for m in messages}


def test_a_demo_episode_bag_holds_the_graph_and_replays_to_the_same_tracking(tmp_path):
    out = tmp_path / "demo"
    demo = resolve_executable("ocmpc_bringup", "demo")
    done = subprocess.run([str(demo), "--out", str(out), "--max-steps", "6", "--record",
                           "--timeout", "240", *FAST], capture_output=True, text=True,
                          timeout=400)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    pushes = json.loads((out / "summary.json").read_text())["steps"]
    bag = out / "episode_bag"
    # the bag holds full names (the graph's are relative; its nodes ran in the root namespace)
    counts = {t.lstrip("/"): n for t, n in _mcap_counts(bag).items()}
    graph_topics = {topics.COLOR_IMAGE, topics.COLOR_INFO, topics.DEPTH_IMAGE, topics.DEPTH_INFO,
                    topics.TF_STATIC, topics.GOAL_IMAGE, topics.SIM_OBJECT_POSES, *REDONE,
                    topics.PUSH, topics.PUSH_STATUS, topics.PREDICTED_OBJECTS,
                    topics.PLAN_MARKERS, topics.PLANNER_STATUS}
    assert {t for t in graph_topics if counts.get(t, 0) == 0} == set(), counts
    assert pushes >= 3
    # one push, one answer, one prediction and one plan per step
    for t in (topics.PUSH, topics.PUSH_STATUS, topics.PREDICTED_OBJECTS, topics.PLAN_MARKERS):
        assert counts[t] == pushes, (t, counts[t], pushes)
    assert counts[topics.TF_STATIC] == 1  # latched, published once
    # a frame before every push and after the last (a keep-last-2 camera stream may drop some
    # for a busy subscriber, so no exact count)
    for t in (topics.COLOR_IMAGE, topics.DEPTH_IMAGE, topics.VIEW_IMAGE, topics.TRACKED_OBJECTS):
        assert counts[t] >= pushes + 1, (t, counts[t])

    # replay everything but perception's own outputs into fresh segmentation + tracker nodes
    live = _tracked_by_stamp(deserialize_message(m.raw, PoseArray)
                             for m in bag_messages(bag, {topics.resolved(topics.TRACKED_OBJECTS)}))
    # the episode starts once the tracker tracks (the demo's observer joins the push subscribers
    # then): an estimate of the scene before the first push is in the bag
    first_push = min(stamp_key(deserialize_message(m.raw, PoseArray).header.stamp)
                     for m in bag_messages(bag, {topics.resolved(topics.PUSH)}))
    assert min(live) < first_push, (min(live), first_push)
    env = isolated_test_env()
    specs = {s.name: s for s in demo_graph()}
    with ProcessGraph(tmp_path / "replay_logs", env) as g:
        for name in ("segmentation", "tracker"):
            g.start_spec(specs[name])
        probe = Probe(g.domain_id)
        try:
            probe.watch(PoseArray, topics.TRACKED_OBJECTS, qos.RELIABLE_QOS)
            node = probe.node  # both nodes are up once they subscribe to their inputs
            probe.spin_until(lambda: node.count_subscribers(topics.COLOR_IMAGE) >= 1
                             and node.count_subscribers(topics.VIEW_IMAGE) >= 1, 60,
                             "segmentation and tracker:\n" + g.log("tracker"))
            probe.spin_until(lambda: "correction model" in g.log("tracker"), 60,  # after that
                             "the tracker's correction model:\n" + g.log("tracker"))
            # it starts once the fresh nodes' inputs are matched (a fixed discovery wait missed
            # the first frames under the suite's load), at half speed: camera streams keep the
            # latest frames, so a tracker slowed by the load would drop some
            inputs = [topics.COLOR_IMAGE, topics.DEPTH_IMAGE, topics.GOAL_IMAGE,
                      topics.PREDICTED_OBJECTS, topics.PUSH_STATUS]
            replay = subprocess.Popen(
                [str(resolve_executable("ocmpc_recording", "replay")), str(bag), "--exclude",
                 *REDONE, "--await", *inputs, "--rate", "0.5"],
                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            probe.spin_until(lambda: replay.poll() is not None, 240, "the replay to finish")
            probe.spin_until(lambda: True, 1)
            assert replay.returncode == 0, replay.stdout.read()
            replayed = _tracked_by_stamp(probe.history.get(topics.TRACKED_OBJECTS, []))
        finally:
            probe.close()
    both = sorted(set(live) & set(replayed))
    assert len(both) >= 0.9 * len(live), (len(both), len(live))
    metres_per_px = ROI_SIDE_M / MODEL_SIZE
    error_px = max(np.nanmax(np.abs(live[k] - replayed[k])) for k in both) / metres_per_px
    print(f"replay: {len(both)}/{len(live)} tracked frames matched, max error {error_px:.3f} px")
    assert error_px <= 1.0, f"replayed tracking differs by {error_px:.2f} px"


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_recorder_told_to_await_estimates_subscribes_to_pushes_after_recording_one(tmp_path):
    """`pushes_after`: the recorder's push subscription, which a planner waits for
    (push_subscribers), appears only once an estimate is in the bag, so the bag's first push
    follows an estimate; a push before it is not recorded."""
    bag = tmp_path / "bag"
    with ProcessGraph(tmp_path / "logs", isolated_test_env()) as g:
        g.start("episode_recorder", "ocmpc_recording", "episode_recorder", ros_args=[
            "-p", f"out:={bag}", "-p", f"pushes_after:={topics.TRACKED_OBJECTS}"])
        probe = Probe(g.domain_id)
        try:
            pushes = probe.node.create_publisher(PoseArray, topics.PUSH, qos.RELIABLE_QOS)
            tracked = probe.node.create_publisher(PoseArray, topics.TRACKED_OBJECTS,
                                                  qos.RELIABLE_QOS)
            probe.spin_until(lambda: tracked.get_subscription_count() >= 1, 60,
                             "the recorder's estimate subscription:\n" + g.log("episode_recorder"))
            probe.spin(1.0)  # its discovery ran twice meanwhile: it saw the push publisher
            assert pushes.get_subscription_count() == 0, "subscribed to pushes before an estimate"
            pushes.publish(PoseArray())
            tracked.publish(PoseArray())
            probe.spin_until(lambda: pushes.get_subscription_count() >= 1, 30,
                             "the recorder's push subscription:\n" + g.log("episode_recorder"))
            pushes.publish(PoseArray())
            probe.spin(1.0)
        finally:
            probe.close()
    counts = {t.lstrip("/"): n for t, n in _mcap_counts(bag).items()}
    assert counts.get(topics.TRACKED_OBJECTS) == 1 and counts.get(topics.PUSH) == 1, counts


def test_random_pushes_are_recorded_and_a_killed_recorder_loses_only_its_video(tmp_path):
    out = tmp_path / "recorded"
    env = isolated_test_env()
    specs = recording_graph(str(out), pushes=40, pushes_per_video=3, seed=3, robot="finger",
                            camera={"camera": "model", "noise": "none"})
    with ProcessGraph(tmp_path / "logs", env) as g:
        g.start_all(specs)
        probe = Probe(g.domain_id)
        try:
            probe.watch(DiagnosticStatus, topics.RECORDER_STATUS, qos.RELIABLE_QOS)

            def mid_video():
                status = probe.latest.get(topics.RECORDER_STATUS)
                values = {kv.key: kv.value for kv in status.values} if status else {}
                return int(values.get("videos", 0)) >= 2 and int(values.get("video_pushes", 0))

            probe.spin_until(mid_video, 120, "two videos and a push into the third:\n"
                             + g.log("push_recorder"))
        finally:
            probe.close()
        before = {p.name: _digest(p) for p in complete_shards(out).values()}
        g.kill("push_recorder")  # a push or more into its video in memory
        recorder = next(s for s in specs if s.name == "push_recorder")
        g.start_spec(recorder, "push_recorder_2")
        assert wait_until(lambda: len(complete_shards(out)) >= len(before) + 2, 120), \
            g.log("push_recorder_2")
    shards = complete_shards(out)
    assert not list(out.glob("*.partial"))
    assert {name: _digest(shards[int(name[6:11])]) for name in before} == before  # untouched
    assert sorted(shards) == list(range(len(shards)))  # numbered on, no gap, no duplicate
    for path in shards.values():
        with open_shard(path) as f:
            assert f["images"].shape[:2] == (1, 4) and f["depth"].shape[:2] == (1, 4)
            assert f["executed"][:].all()
    data = TransitionData.load(out)
    assert np.isfinite(data.centres_px[data.mask[:, None, :].repeat(4, 1)]).all()
    moved = np.linalg.norm(np.diff(data.centres_m, axis=1), axis=-1)
    assert np.nanmax(moved, axis=2).mean() > 0.005  # the pushes moved objects (mean > 5 mm)
