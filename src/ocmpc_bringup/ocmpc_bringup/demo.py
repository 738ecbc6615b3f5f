"""`ros2 run ocmpc_bringup demo`: one closed-loop episode of the whole graph on the simulated cell.

Starts sim_bridge, segmentation, tracker, planner and goal_publisher (or, with `--goal-image`,
`goal_image publish` of a saved goal) as separate processes in an isolated ROS domain (no ros2
launch needed), follows the episode from this process (a recorder node), prints the distance to
the goal after every push (ground truth), and writes `summary.json`, `episode.gif` (frames with
tracked centres, goal markers and the executed push), `distance.png` and `goal_match.png`
(segmentation's goal match picture) to --out, with every node's log in `--out/logs`.
`--scripted` runs the earlier scripted-push smoke demo.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from ocmpc_core.push_answer import Outcome, PushAnswer, at_or_after
from ocmpc_core.stamps import seconds

from .demo_graph import PROFILE_VARIABLES, demo_graph
from .process_graph import ProcessGraph, isolated_ros_env

# tracked estimates the observer waits for before it subscribes to the pushes (two: the recorder,
# which subscribed to the tracker's topic at its start, has most likely matched its publisher too)
TRACKED_BEFORE_PUSHES = 2
TRACKER_WAIT_WARN_S = 60.0  # then the demo says what the episode waits for


class DemoObserver:
    """Follows the episode over DDS: frames, tracked estimates, pushes, ground truth, planner
    status.
    """

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticStatus
        from geometry_msgs.msg import PoseArray
        from sensor_msgs.msg import Image

        from ocmpc_core import qos, topics
        from ocmpc_sim_bridge.goal_publisher_node import SIM_GOAL_POSES

        self.rclpy, self.topics, self.qos = rclpy, topics, qos
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("demo_recorder", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.history: dict[str, list] = {}
        subs = [
            (Image, topics.VIEW_IMAGE, qos.SENSOR_QOS),  # the models' view: small frames
            (PoseArray, topics.TRACKED_OBJECTS, qos.RELIABLE_QOS),
            (PoseArray, topics.SIM_OBJECT_POSES, qos.RELIABLE_QOS),
            (PoseArray, SIM_GOAL_POSES, qos.LATCHED_QOS),
            (DiagnosticStatus, topics.PLANNER_STATUS, qos.RELIABLE_QOS),
            (DiagnosticStatus, topics.PUSH_STATUS, qos.RELIABLE_QOS),
            (DiagnosticStatus, topics.SIM_ARM_STATUS, qos.RELIABLE_QOS),
            (Image, topics.GOAL_MATCH_IMAGE, qos.LATCHED_QOS),
        ]
        for msg_type, topic, profile in subs:
            self._subscribe(msg_type, topic, profile)
        self._push_type, self._joined, self._since = PoseArray, False, time.monotonic()
        # The planner's first push waits for this observer's /ocmpc/push subscription (its
        # push_subscribers), made once the tracker's estimates arrive: the tracker (a torch
        # import and a model load) can come up seconds after the planner, and the episode's
        # gif and bag show its estimates from the first push on.
        self.node.create_timer(0.05, self._join_pushes_once_tracking)

    def _subscribe(self, msg_type, topic: str, qos) -> None:
        self.node.create_subscription(
            msg_type, topic, lambda m, t=topic: self.history.setdefault(t, []).append(m), qos)

    def _join_pushes_once_tracking(self) -> None:
        tracking = len(self.history.get(self.topics.TRACKED_OBJECTS, [])) >= TRACKED_BEFORE_PUSHES
        if tracking and not self._joined:
            self._joined = True
            self._subscribe(self._push_type, self.topics.PUSH, self.qos.RELIABLE_QOS)
        elif not self._joined and time.monotonic() - self._since > TRACKER_WAIT_WARN_S:
            self._since = float("inf")  # said once
            print(f"demo: no tracked estimates on {self.topics.TRACKED_OBJECTS} after "
                  f"{TRACKER_WAIT_WARN_S:.0f} s; the episode starts once the tracker tracks "
                  "(see logs/tracker.log)", flush=True)

    def first_from(self, topic: str, stamp_s: float):
        """The first message on `topic` stamped `stamp_s` or later (None if there is none)."""
        return next((m for m in self.history.get(topic, [])
                     if at_or_after(seconds(m.header.stamp), stamp_s)), None)

    def answer(self, push_stamp_s: float) -> PushAnswer | None:
        """The executor's answer to the push stamped `push_stamp_s` (None: none came)."""
        statuses = self.history.get(self.topics.PUSH_STATUS, [])
        answers = (PushAnswer.from_status(m) for m in statuses)
        return next((a for a in answers if a.push_s is not None and a.answers(push_stamp_s)), None)

    def outcome_of(self, push_msg) -> tuple[PushAnswer | None, float]:
        """The executor's answer to a push (None: none came) and the stamp from which the
        world shows its result: the frame the answer names (the arm moves in real time: frames
        right after the push message still show the scene before it), else the push's own."""
        stamp = seconds(push_msg.header.stamp)
        answer = self.answer(stamp)
        return answer, stamp if answer is None or answer.frame_s is None else answer.frame_s

    def wait_for_last_push_outcome(self, timeout_s: float) -> None:
        """Spin until the last push has its answer and a ground-truth pose message after the
        frame that answer names (the summary's last step), or `timeout_s` passes."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            pushes = self.history.get(self.topics.PUSH, [])
            if not pushes:
                return
            answer, after = self.outcome_of(pushes[-1])
            if answer is not None and self.first_from(self.topics.SIM_OBJECT_POSES, after):
                return
            self.executor.spin_once(timeout_sec=0.05)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def _draw(rgb: np.ndarray, camera, tracked, goal, push, scale: int = 4) -> np.ndarray:
    import cv2

    img = cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    to_px = lambda p: tuple(int(v) for v in (camera.project(p)[0] + 0.5) * scale)  # noqa: E731
    for g in goal:
        c = to_px(g)
        cv2.drawMarker(img, c, (255, 200, 0), cv2.MARKER_STAR, 18, 2)
    for t in tracked:
        cv2.circle(img, to_px(t), 7, (0, 170, 0), 2)
    if push is not None:
        cv2.arrowedLine(
            img, to_px([*push[0], 0.0]), to_px([*push[1], 0.0]), (20, 20, 20), 2, tipLength=0.25
        )
    return img


def run_episode(
    out: Path,
    seed: int,
    goal_distance: float,
    max_steps: int,
    timeout: float,
    tracker: dict | None = None,
    camera: dict | None = None,
    robot: str = "sawyer",
    record: bool = False,
    compile: bool = True,
    goal_image: Path | None = None,
    params_file: Path | None = None,
    live_port: int | None = None,
) -> int:
    import shutil

    from ocmpc_core.model_view import ModelView
    from ocmpc_core.pose_messages import msg_to_poses
    from ocmpc_sim_bridge.camera_presets import DEFAULT_PRESET, cell_config
    from ocmpc_sim_bridge.goal_publisher_node import SIM_GOAL_POSES

    from .goal_file import GoalFileError, load_goal

    saved_goal = None
    if goal_image is not None:
        try:
            saved_goal = load_goal(goal_image)  # refused before any node starts
        except GoalFileError as exc:
            print(f"demo: {exc}", file=sys.stderr)
            return 2
        if saved_goal.true_poses is None:
            print(f"demo: {goal_image} has no simulator poses beside it: distances and success "
                  "by ground truth are not known, the planner's verdict is reported")
    out.mkdir(parents=True, exist_ok=True)
    env = isolated_ros_env()
    os.environ.update({k: env[k] for k in PROFILE_VARIABLES if k in env})  # for the recorder
    print(f"demo: ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, logs in {out / 'logs'}", flush=True)
    # the GIF: segmentation's model views, with the true camera's projections drawn on them
    c = camera or {}
    view = ModelView.for_camera(
        cell_config(
            str(c.get('camera', DEFAULT_PRESET)),
            int(c.get('image_width', 0)),
            int(c.get('image_height', 0)),
        ).camera_model()
    )
    bag = out / "episode_bag" if record else None
    if bag is not None and bag.exists():
        shutil.rmtree(bag)  # the previous demo's recording
    final_per_object = None
    frames, distances, push_log, answers = [], [], [], []
    with ProcessGraph(out / "logs", env) as graph:
        specs = demo_graph(
            seed=seed,
            goal_distance_m=goal_distance,
            max_steps=max_steps,
            tracker=tracker,
            # the episode starts once its pushes reach the executor, this observer and the
            # recorder (if recording): discovery between processes started together takes seconds
            planner={"push_subscribers": 2 + (bag is not None), **({} if compile else
                                                                    {"compile": False})},
            camera=camera,
            robot=robot,
            record=str(bag) if bag is not None else None,
            goal_image=None if goal_image is None else str(Path(goal_image).resolve()),
            params_file=None if params_file is None else str(Path(params_file).resolve()),
            live_view=None if live_port is None else {"port": live_port},
        )
        rec = DemoObserver(graph.domain_id)
        t = rec.topics
        graph.start_all(specs)  # the first push waits for the tracker (this observer) and recorder
        if live_port is not None:
            print(f"live view: ws://127.0.0.1:{live_port} (Foxglove: Open connection -> Foxglove "
                  "WebSocket; layout: docs/foxglove_layout.json)", flush=True)
        state = "timeout"
        try:
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and state == "timeout":
                rec.spin(0.1)
                for status in rec.history.get(t.PLANNER_STATUS, []):
                    value = {kv.key: kv.value for kv in status.values}.get("state")
                    if value in ("done", "failed"):
                        state = value
            rec.spin(0.5)  # the last frames
            rec.wait_for_last_push_outcome(5.0)  # its answer and the world after it
        finally:
            rec.close()
    from ocmpc_core.image_codec import decode_rgb

    goal_msgs, truth_msgs = (
        rec.history.get(SIM_GOAL_POSES, []),
        rec.history.get(t.SIM_OBJECT_POSES, []),
    )
    goal = None  # the goal's true object positions (N, 3)
    if saved_goal is not None:
        goal = None if saved_goal.true_poses is None else saved_goal.true_poses[:, :3]
    elif goal_msgs:
        goal = msg_to_poses(goal_msgs[-1])[0]
    if goal is not None and truth_msgs:
        pushes = rec.history.get(t.PUSH, [])
        distances.append(
            float(
                np.linalg.norm(msg_to_poses(truth_msgs[0])[0][:, :2] - goal[:, :2], axis=1).mean()
            )
        )
        print(f"step 0: mean distance to goal {distances[0]:.3f} m")
        for k, push_msg in enumerate(pushes, 1):
            answer, after = rec.outcome_of(push_msg)
            answers.append(answer)
            truth = rec.first_from(t.SIM_OBJECT_POSES, after)
            image = rec.first_from(t.VIEW_IMAGE, after)
            if truth is None:
                break
            final_per_object = np.linalg.norm(msg_to_poses(truth)[0][:, :2] - goal[:, :2], axis=1)
            d = float(final_per_object.mean())
            distances.append(d)
            push = msg_to_poses(push_msg)[0][:, :2]
            push_log.append(push.tolist())
            print(f"step {k}: mean distance to goal {d:.3f} m")
            if image is not None and (image.width, image.height) == (view.size, view.size):
                tracked = rec.first_from(t.TRACKED_OBJECTS, seconds(image.header.stamp))
                centres = (
                    msg_to_poses(tracked)[0] if tracked is not None else msg_to_poses(truth)[0]
                )
                frames.append(_draw(decode_rgb(image), view.view_camera, centres, goal, push))
    goal_ok = bool(goal_msgs) or saved_goal is not None
    match = rec.history.get(t.GOAL_MATCH_IMAGE, [])
    if match:  # segmentation's picture of the goal match: the task (first) and the end (last)
        import cv2

        for name, msg in (("goal_match.png", match[0]), ("goal_match_end.png", match[-1])):
            cv2.imwrite(str(out / name), decode_rgb(msg)[:, :, ::-1])
    per_step = {}  # the status after push k carries push k's timings (camera frame -> push, plan)
    for st in rec.history.get(t.PLANNER_STATUS, []):
        values = {kv.key: kv.value for kv in st.values}
        if "image_to_push_ms" in values:
            per_step[values["step"]] = (float(values["image_to_push_ms"]),
                                        float(values.get("plan_ms", "nan")),
                                        values.get("rollout", "unknown"))
    latencies = [v[0] for v in per_step.values()]
    summary = {
        # ground truth: every object within 2 cm of its goal; the planner's own verdict beside it
        # (None: a saved goal without the simulator's poses, no ground truth to measure against)
        "success": None if goal is None else (
            final_per_object is not None and bool(final_per_object.max() < 0.02)),
        "final_distance_per_object_m": None
        if final_per_object is None
        else final_per_object.tolist(),
        "planner_state": state,
        "steps": len(push_log),
        "image_to_push_ms_median": float(np.median(latencies)) if latencies else None,
        "image_to_push_ms": latencies,
        "plan_ms": [v[1] for v in per_step.values()],
        # which rollout scored each push's plan: eager until the background compile is ready
        "rollout": [v[2] for v in per_step.values()],
        "initial_distance_m": distances[0] if distances else None,
        "final_distance_m": distances[-1] if distances else None,
        "distance_m": distances,
        "pushes_m": push_log,
        **execution_summary(answers, rec.history.get(t.SIM_ARM_STATUS, [])),
        "goal_distance_per_object_m": goal_distance,
        "seed": seed,
        "goal_image": None if goal_image is None else str(goal_image),
        "episode_bag": str(bag) if bag is not None and (bag / "metadata.yaml").is_file() else None,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if frames:
        import imageio.v2 as imageio

        imageio.mimsave(out / "episode.gif", frames, duration=0.5, loop=0)
    if distances:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.2))
        ax.plot(range(len(distances)), distances, "o-")
        ax.axhline(0.02, color="grey", ls="--", label="success (2 cm)")
        ax.set_xlabel("push")
        ax.set_ylabel("mean distance to goal (m)")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "distance.png", dpi=90)
        plt.close(fig)
    verdict = {None: "no ground truth", True: "SUCCESS", False: "no success"}[summary["success"]]
    metres = lambda v: "n/a" if v is None else f"{v:.3f}"  # noqa: E731
    print(
        f"demo: {verdict} by ground truth (planner: "
        f"{state}) after {len(push_log)} pushes, mean distance "
        f"{metres(summary['initial_distance_m'])} -> "
        f"{metres(summary['final_distance_m'])} m, camera frame -> push median "
        f"{_ms(summary['image_to_push_ms_median'])}; wrote {out}/summary.json, episode.gif, "
        "distance.png" + (f", the episode's bag {summary['episode_bag']}"
                          if summary["episode_bag"] else "")
    )
    wall = summary["push_wall_s_median"]
    print(
        f"demo: pushes executed {summary['pushes_executed']}, not executed "
        f"{summary['pushes_not_executed']}, rejected {summary['pushes_rejected']}, unanswered "
        f"{summary['pushes_unanswered']}; push -> next frame median "
        f"{'n/a' if wall is None else f'{wall:.2f} s'}"
        + ("" if summary["arm_link_contacts"] is None else
           f"; arm trajectories {summary['arm_trajectories']} (rejected "
           f"{summary['arm_trajectories_rejected']}), arm link contacts "
           f"{summary['arm_link_contacts']}")
    )
    paths = summary["rollout"]
    if paths:
        counts = ", ".join(f"{paths.count(p)} {p}" for p in dict.fromkeys(paths))
        print(f"demo: rollout per push: {counts} (push {paths.index('compiled') + 1} first "
              "compiled)" if "compiled" in paths else f"demo: rollout per push: {counts}")
    if saved_goal is not None and goal is None:
        return 0 if state == "done" else 1
    return 0 if goal_ok and distances else 1


def execution_summary(answers: list, arm_statuses: list) -> dict:
    """What the executor did: pushes executed / not / rejected / unanswered, seconds from each
    push message to the frame after it (the arm's whole motion), and the simulated arm's link
    contacts (other than the finger's; none with the floating finger)."""
    outcomes = [None if a is None else a.outcome for a in answers]
    walls = [a.frame_s - a.push_s for a in answers
             if a is not None and a.executed and None not in (a.frame_s, a.push_s)]
    arm = {kv.key: int(kv.value) for kv in arm_statuses[-1].values} if arm_statuses else {}
    return {
        "pushes_executed": outcomes.count(Outcome.DONE),
        "pushes_not_executed": outcomes.count(Outcome.NOT_EXECUTED),
        "pushes_rejected": outcomes.count(Outcome.REJECTED),
        "pushes_unanswered": outcomes.count(None),
        "push_wall_s_median": float(np.median(walls)) if walls else None,
        "arm_trajectories": arm.get("trajectories"),
        "arm_trajectories_rejected": arm.get("rejected"),
        "arm_link_contacts": arm.get("link_contacts"),
    }


def _ms(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.1f} ms"


def run_scripted(out: Path, pushes: int, seed: int, timeout: float) -> int:
    out.mkdir(parents=True, exist_ok=True)
    with ProcessGraph(out / "logs", isolated_ros_env()) as graph:
        graph.start(
            "sim_bridge", "ocmpc_sim_bridge", "sim_bridge", ros_args=["-p", f"seed:={seed}"]
        )
        graph.start(
            "scripted_pusher",
            "ocmpc_sim_bridge",
            "scripted_pusher",
            ros_args=["-p", f"out_dir:={out}", "-p", f"n_pushes:={pushes}"],
        )
        code = graph.wait("scripted_pusher", timeout)
    print(f"demo (scripted): exit {code}; wrote {out}/episode.gif and summary.json")
    return code


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/demo", help="output folder (default: out/demo)")
    ap.add_argument("--seed", type=int, default=0, help="scene seed (default: 0)")
    ap.add_argument(
        "--goal-distance",
        type=float,
        default=0.15,
        help="each object's goal distance (m, default 0.15)",
    )
    ap.add_argument("--max-steps", type=int, default=40, help="push budget (default 40)")
    ap.add_argument(
        "--timeout", type=float, default=300.0, help="seconds before giving up (default: 300)"
    )
    ap.add_argument(
        "--associate",
        choices=("true", "false"),
        default=None,
        help="the tracker's 'associate' parameter (default: the node's default)",
    )
    ap.add_argument(
        "--scripted", action="store_true", help="scripted pushes instead of the planner"
    )
    ap.add_argument("--pushes", type=int, default=6, help="with --scripted: pushes to execute")
    ap.add_argument(
        "--camera",
        default=None,
        help="sim camera preset: model, kinect2_hd, kinect2_qhd (default), kinect2_sd",
    )
    ap.add_argument(
        "--image-size",
        type=int,
        nargs=2,
        default=None,
        metavar=("W", "H"),
        help="override the preset's image size",
    )
    ap.add_argument("--noise", choices=("none", "kinect2"), default=None, help="sensor noise")
    ap.add_argument("--robot", choices=("finger", "sawyer"), default="sawyer",
                    help="sawyer (default): the simulated arm behind push_executor, as on the "
                    "real cell; finger: the bridge's floating finger (fast)")
    ap.add_argument("--record", action="store_true",
                    help="record every topic of the episode to --out/episode_bag (rosbag2 MCAP)")
    ap.add_argument("--compile", action=argparse.BooleanOptionalAction, default=True,
                    help="the planner compiles its rollout in the background (default; it plans "
                    "eager meanwhile); --no-compile: eager throughout (same pushes)")
    ap.add_argument("--goal-image", type=Path, default=None,
                    help="a saved goal (goal_image capture) instead of a rendered one; its YAML's "
                    "simulator poses, if any, measure success")
    ap.add_argument("--live", type=int, nargs="?", const=8765, default=None, metavar="PORT",
                    help="watch the episode in Foxglove: live_view on ws://127.0.0.1:PORT "
                    "(default 8765)")
    ap.add_argument("--params-file", type=Path, default=None,
                    help="every node's parameters (default: the shipped config/sim.yaml; the "
                    "options above are applied on top)")
    a = ap.parse_args(argv)
    out = Path(a.out).resolve()
    if a.params_file is not None and not a.params_file.is_file():
        ap.error(f"--params-file {a.params_file}: no such file")
    try:
        if a.scripted:
            return run_scripted(out, a.pushes, a.seed, a.timeout)
        tracker = {"associate": a.associate == "true"} if a.associate else None
        camera = {k: v for k, v in (("camera", a.camera), ("noise", a.noise)) if v is not None}
        if a.image_size:
            camera.update(image_width=a.image_size[0], image_height=a.image_size[1])
        return run_episode(out, a.seed, a.goal_distance, a.max_steps, a.timeout, tracker, camera,
                           a.robot, a.record, a.compile, a.goal_image, a.params_file, a.live)
    except TimeoutError as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
