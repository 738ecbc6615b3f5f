"""Issue 7's fault rows, with real processes over DDS: a model that outputs NaN, bad model files at
start, a 30 Hz camera while planning, a node killed and restarted mid-episode, and a sim reset
during a push.
"""

import json
import os
import pickle
import time

import numpy as np
import pytest
import torch
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from std_srvs.srv import Trigger

from ocmpc_bringup.process_graph import ProcessGraph
from ocmpc_core import qos, topics
from ocmpc_models.forward_model import ForwardModel

from ros_probe import FAST_CAMERA, Probe, isolated_test_env

pytestmark = pytest.mark.graph
SCENE = FAST_CAMERA + ["-p", "seed:=3", "-p", "n_objects:=2"]


def _state(status: DiagnosticStatus) -> dict:
    return {kv.key: kv.value for kv in status.values}


def _start_graph(g: ProcessGraph, planner_args: list[str], rate_hz: float = 2.0) -> None:
    """The cell and the graph. Two push subscribers, the bridge's finger and the test's probe:
    the episode starts once the probe has matched the planner and sees its every push and status
    (discovery between processes started together takes seconds on a loaded machine)."""
    g.start(
        "sim_bridge",
        "ocmpc_sim_bridge",
        "sim_bridge",
        ros_args=SCENE + ["-p", f"publish_rate_hz:={rate_hz}"],
    )
    g.start("segmentation", "ocmpc_perception", "segmentation")
    g.start("tracker", "ocmpc_perception", "tracker")
    # eager: the background compile is test_full_graph's subject; here it would only take CPU
    g.start("planner", "ocmpc_planner", "planner",
            ros_args=["-p", "push_subscribers:=2", *planner_args, "-p", "compile:=false"])
    g.start(
        "goal_publisher",
        "ocmpc_sim_bridge",
        "goal_publisher",
        ros_args=SCENE + ["-p", "goal_distance_m:=0.08"],
    )


def _logs(g: ProcessGraph) -> str:
    return "\n".join(f"--- {n}\n{g.log(n)[-1500:]}" for n in g.procs)


def test_a_model_that_outputs_nan_never_gets_a_push_published(tmp_path):
    model = ForwardModel()
    with torch.no_grad():
        for p in model.parameters():
            p.fill_(float("nan"))
    model.save(tmp_path / "nan_model")
    env = isolated_test_env()
    with ProcessGraph(tmp_path, env) as g:
        probe = Probe(g.domain_id)
        try:
            probe.watch_all(
                [
                    (PoseArray, topics.PUSH, qos.RELIABLE_QOS),
                    (DiagnosticStatus, topics.PLANNER_STATUS, qos.RELIABLE_QOS),
                ]
            )
            _start_graph(g, ["-p", f"forward_model:={tmp_path / 'nan_model'}",
                             "-p", "max_plan_failures:=3"])
            try:
                probe.spin_until(
                    lambda: (
                        _state(probe.latest[topics.PLANNER_STATUS]).get("state") == "failed"
                        if topics.PLANNER_STATUS in probe.latest
                        else False
                    ),
                    120,
                    "the planner to give up",
                )
            except AssertionError as exc:
                raise AssertionError(f"{exc}\n{_logs(g)}") from None
            assert "not finite in 3 plans in a row" in probe.latest[topics.PLANNER_STATUS].message
            # the probe may join after the first statuses went out; the planner's log has them all
            probe.spin_until(
                lambda: g.log("planner").count("step skipped, nothing published") == 2,
                10,
                "two skipped steps in the planner's log:\n" + g.log("planner"),
            )
            assert topics.PUSH not in probe.history, "a push was published from a NaN model"
            assert (
                g.procs["planner"].poll() is None
            )  # still serving (a new goal could start it again)
        finally:
            probe.close()
        codes = g.stop_all()
    assert all(c == 0 for c in codes.values()), codes


class _Payload:
    """A pickle that would create a file if anything ever unpickled it."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _bad_files(tmp_path) -> dict[str, tuple[str, str]]:
    """case -> (weights stem, text the error must contain)."""
    good = tmp_path / "good"
    ForwardModel().save(good)
    data = (tmp_path / "good.safetensors").read_bytes()
    cases = {}
    (tmp_path / "corrupt.safetensors").write_bytes(os.urandom(4096))
    (tmp_path / "truncated.safetensors").write_bytes(data[: len(data) // 3])
    (tmp_path / "pickled.safetensors").write_bytes(
        pickle.dumps(_Payload(str(tmp_path / "EXECUTED")))
    )
    for name in ("corrupt", "truncated", "pickled"):
        (tmp_path / f"{name}.json").write_text((tmp_path / "good.json").read_text())
    (tmp_path / "wrong_shape.safetensors").write_bytes(data)
    config = json.loads((tmp_path / "good.json").read_text())
    config["feature_dim"] = 2 * config["feature_dim"]
    (tmp_path / "wrong_shape.json").write_text(json.dumps(config))
    cases["missing"] = (str(tmp_path / "missing"), "not found")
    cases["corrupt"] = (str(tmp_path / "corrupt"), "corrupt.safetensors")
    cases["truncated"] = (str(tmp_path / "truncated"), "truncated.safetensors")
    cases["wrong_shape"] = (str(tmp_path / "wrong_shape"), "tensor shapes do not match")
    cases["pickled"] = (str(tmp_path / "pickled"), "refusing to load it")
    return cases


def test_the_episode_waits_until_every_push_subscriber_it_was_told_of_has_matched(tmp_path):
    """push_subscribers:=2 (the bridge's finger and a monitor): with the monitor absent, the
    planner has frame, estimate and goal but pushes nothing and says why; once the monitor
    subscribes, it receives the episode's every push from the first on."""
    with ProcessGraph(tmp_path, isolated_test_env()) as g:
        probe = Probe(g.domain_id)
        try:
            probe.watch(DiagnosticStatus, topics.PLANNER_STATUS, qos.RELIABLE_QOS)
            _start_graph(g, ["-p", "max_steps:=3"])
            waiting = "waiting for the push executor: 1 of 2 subscription(s)"
            probe.spin_until(lambda: waiting in g.log("planner"), 90,
                             "the planner to wait:\n" + _logs(g))
            probe.spin(2.0)
            assert topics.PLANNER_STATUS not in probe.latest, "an episode started without it"
            probe.watch(PoseArray, topics.PUSH, qos.RELIABLE_QOS)  # the monitor subscribes
            try:
                probe.spin_until(
                    lambda: _state(probe.latest.get(topics.PLANNER_STATUS, DiagnosticStatus())
                                   ).get("state") in ("done", "failed"), 120, "the episode's end")
            except AssertionError as exc:
                raise AssertionError(f"{exc}\n{_logs(g)}") from None
            steps = [_state(m) for m in probe.history[topics.PLANNER_STATUS]]
            pushed = [st for st in steps if "image_to_push_ms" in st]
            # the last push and the end status travel on two topics (no order between them):
            # give the push a moment to arrive before counting (a lost one still fails)
            pushes = lambda: len(probe.history.get(topics.PUSH, []))  # noqa: E731
            try:
                probe.spin_until(lambda: pushes() >= len(pushed), 5.0, "every push")
            except AssertionError:
                pass
            assert len(pushed) >= 1 and pushes() == len(pushed), (pushes(), steps)
        finally:
            probe.close()
        codes = g.stop_all()
    assert all(c == 0 for c in codes.values()), codes


def test_a_late_answer_to_an_earlier_push_does_not_end_the_push_in_flight(tmp_path):
    """The probe is the executor (the bridge's arm idles): it leaves push 1 unanswered past the
    planner's timeout, answers it while push 2 is in flight, then answers push 2. The planner
    ignores the first answer (and says so): push 3 comes only after push 2's own answer."""
    from ocmpc_core.push_answer import answer_values
    from ocmpc_core.stamps import seconds

    with ProcessGraph(tmp_path, isolated_test_env()) as g:
        probe = Probe(g.domain_id)
        try:
            probe.watch(PoseArray, topics.PUSH, qos.RELIABLE_QOS)
            answers = probe.node.create_publisher(DiagnosticStatus, topics.PUSH_STATUS,
                                                  qos.RELIABLE_QOS)
            g.start("sim_bridge", "ocmpc_sim_bridge", "sim_bridge",
                    ros_args=SCENE + ["-p", "robot:=sawyer", "-p", "publish_rate_hz:=5.0"])
            g.start("segmentation", "ocmpc_perception", "segmentation")
            g.start("tracker", "ocmpc_perception", "tracker",
                    ros_args=["-p", "push_timeout_s:=1.0"])
            # push 1 times out after 6 s; push 2 then waits 6 s, long enough to be answered
            g.start("planner", "ocmpc_planner", "planner", ros_args=[
                "-p", "compile:=false", "-p", "push_timeout_s:=6.0", "-p", "max_steps:=4"])
            g.start("goal_publisher", "ocmpc_sim_bridge", "goal_publisher",
                    ros_args=SCENE + ["-p", "goal_distance_m:=0.08"])
            pushes = lambda: probe.history.get(topics.PUSH, [])  # noqa: E731

            def answer(push: PoseArray) -> float:
                probe.spin_until(lambda: answers.get_subscription_count() >= 2, 30, "listeners")
                now = probe.node.get_clock().now().to_msg()
                answers.publish(DiagnosticStatus(
                    level=DiagnosticStatus.OK, name="probe/push", message="done",
                    values=answer_values(push.header.stamp, now)))
                return seconds(now)

            try:
                probe.spin_until(lambda: len(pushes()) >= 2, 120,
                                 "push 1, its timeout, push 2:\n" + _logs(g))
                late_at = answer(pushes()[0])  # push 1's answer, while push 2 is in flight
                probe.spin_until(lambda: "ignored a push status" in g.log("planner"), 10,
                                 "the planner ignoring it:\n" + g.log("planner"))
                probe.spin(2.0)
                assert len(pushes()) == 2, "push 1's late answer ended push 2"
                answered_at = answer(pushes()[1])
                probe.spin_until(lambda: len(pushes()) >= 3, 60, "push 3:\n" + _logs(g))
            except AssertionError as exc:
                raise AssertionError(f"{exc}\n{_logs(g)}") from None
            assert seconds(pushes()[2].header.stamp) > answered_at > late_at
        finally:
            probe.close()
        codes = g.stop_all()
    assert all(c == 0 for c in codes.values()), codes


@pytest.mark.parametrize("case", ["missing", "corrupt", "truncated", "wrong_shape", "pickled"])
def test_each_bad_model_file_is_refused_by_the_planners_loader_naming_file_and_reason(
        tmp_path, case):
    """What the planner node calls at start (`ForwardModel.load`), for each bad file; the node
    turns any such WeightsError into its exit (the next test runs the node on two of them)."""
    from ocmpc_models.weights_file import WeightsError

    stem, text = _bad_files(tmp_path)[case]
    with pytest.raises(WeightsError) as refused:
        ForwardModel.load(stem)
    assert text in str(refused.value) and os.path.basename(stem) in str(refused.value)
    assert not (tmp_path / "EXECUTED").exists(), "a pickle in a weights file was executed"


def test_bad_model_files_stop_the_planner_with_the_file_named_and_pickles_never_run(tmp_path):
    """Two planner processes, a missing file and a pickle (each a WeightsError, as every case of
    the test above): exit code 2, the file and reason in the log, no traceback, nothing run."""
    env = isolated_test_env()
    cases = {k: v for k, v in _bad_files(tmp_path).items() if k in ("missing", "pickled")}
    with ProcessGraph(tmp_path / "logs", env) as g:
        for case, (stem, text) in cases.items():
            g.start(case, "ocmpc_planner", "planner", ros_args=["-p", f"forward_model:={stem}"])
        for case, (stem, text) in cases.items():
            assert g.wait(case, 60) == 2, g.log(case)
            log = g.log(case)
            assert text in log and os.path.basename(stem) in log and "Traceback" not in log, log
        # the tracker falls back to no correction, says which file, and keeps serving
        g.start(
            "tracker",
            "ocmpc_perception",
            "tracker",
            ros_args=["-p", f"correction_model:={tmp_path / 'pickled'}"],
        )
        probe = Probe(g.domain_id)
        try:
            probe.spin_until(
                lambda: "running without correction" in g.log("tracker"),
                60,
                "the tracker's fallback",
            )
            assert (
                str(tmp_path / "pickled") in g.log("tracker") and g.procs["tracker"].poll() is None
            )
        finally:
            probe.close()
    assert not (tmp_path / "EXECUTED").exists(), "a pickle in a weights file was executed"


def test_graph_rides_out_a_30_hz_camera_a_killed_tracker_and_a_reset_during_a_push(tmp_path):
    env = isolated_test_env()
    with ProcessGraph(tmp_path, env) as g:
        # six pushes: two, the tracker killed and restarted, two more, one with a reset, a last
        _start_graph(g, ["-p", "max_steps:=6"], rate_hz=30.0)
        probe = Probe(g.domain_id)
        try:
            probe.watch_all(
                [
                    (PoseArray, topics.PUSH, qos.RELIABLE_QOS),
                    (DiagnosticStatus, topics.PLANNER_STATUS, qos.RELIABLE_QOS),
                    (DiagnosticStatus, topics.PUSH_STATUS, qos.RELIABLE_QOS),
                ]
            )
            pushes = lambda: len(probe.history.get(topics.PUSH, []))  # noqa: E731
            ages: dict[str, list[float]] = {
                topics.DETECTED_OBJECTS: [],
                topics.TRACKED_OBJECTS: [],
            }
            for topic, store in ages.items():  # how old each frame is when its result comes out
                probe.node.create_subscription(
                    PoseArray,
                    topic,
                    lambda m, store=store: store.append(
                        time.time() - (m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
                    ),
                    qos.RELIABLE_QOS,
                )

            def wait_pushes(n: int, what: str) -> None:
                try:
                    probe.spin_until(lambda: pushes() >= n, 150, what)
                except AssertionError as exc:
                    raise AssertionError(f"{exc}\n{_logs(g)}") from None

            wait_pushes(2, "two pushes")
            assert g.kill("tracker") == -9  # a crash, mid-episode
            g.start("tracker_restarted", "ocmpc_perception", "tracker")
            wait_pushes(4, "pushes after the tracker was restarted")
            # a reset arriving while the bridge executes a push: it is served after the push is
            # answered
            wait_pushes(5, "a fifth push")
            assert probe.call(Trigger, topics.SIM_RESET, Trigger.Request()).success
            probe.spin_until(
                lambda: len(probe.history.get(topics.PUSH_STATUS, [])) >= 5,
                10,
                "the fifth push's answer",
            )
            try:
                probe.spin_until(
                    lambda: (
                        _state(probe.latest[topics.PLANNER_STATUS]).get("state")
                        in ("done", "failed")
                    ),
                    180,
                    "the episode to end with a status",
                )
            except AssertionError as exc:
                raise AssertionError(f"{exc}\n{_logs(g)}") from None
            pushed = [
                _state(s)
                for s in probe.history[topics.PLANNER_STATUS]
                if "frames_behind" in _state(s)
            ]
            behind = [int(s["frames_behind"]) for s in pushed]
            latency = [float(s["image_to_push_ms"]) for s in pushed]
            det_ms, trk_ms = (
                1000 * np.array(ages[t]) for t in (topics.DETECTED_OBJECTS, topics.TRACKED_OBJECTS)
            )
            print(
                f"30 Hz camera, {pushes()} pushes: frame age when its detections come out median "
                f"{np.median(det_ms):.0f} ms (p90 {np.percentile(det_ms, 90):.0f}, {len(det_ms)} "
                "frames), when its "
                f"tracked estimate comes out median {np.median(trk_ms):.0f} ms (p90 "
                f"{np.percentile(trk_ms, 90):.0f}); "
                f"frame -> push {np.round(latency).astype(int).tolist()} ms; frames newer than "
                "the planned-from "
                f"one at push time {behind}"
            )
            # queue depth in frames = age / (1/30 s): a backlog would make it grow far past the 5
            # frames
            # an image subscription may hold; the latest frames are the ones being processed
            assert np.median(det_ms) < 5 * 1000 / 30 and np.median(trk_ms) < 10 * 1000 / 30, (
                det_ms,
                trk_ms,
            )
            assert all(p.poll() is None for p in g.procs.values()), _logs(g)
        finally:
            probe.close()
        codes = g.stop_all()
    assert all(c == 0 for c in codes.values()), codes
