"""`ros2 run ocmpc_sawyer push_executor`: /ocmpc/push -> the Sawyer, on the real cell and on the
simulated one alike.

Each push: the shared push envelope, the finger-tip path (above the start, down, the stroke, up),
IK for every waypoint, the start against the latest depth frame (the finger must not land on an
object; `start_check:=false` where no depth camera is wired), one JointTrajectory timed at
`speed_ratio` of the joint velocity limits, with waypoint velocities, stamped 0 ("start now": a
controller whose clock differs skips no points) and ending at the park pose. It goes to the
controller as a FollowJointTrajectory goal (`controller_interface:=action`, the default:
`/<controller>/follow_joint_trajectory` with path and goal tolerances and a goal time); the
controller's result decides, /joint_states cross-check it. `controller_interface:=topic` publishes
the trajectory on the controller's topic and watches /joint_states until the arm is parked. Answers
on /ocmpc/push/status as the sim bridge's finger does: `OK done` (with `push_stamp` and the
`frame_stamp` of the first colour frame taken after the arm parked), `WARN not executed: …` (a
start on an object, unreachable, the controller rejected or aborted the goal (its error code and
message), the arm did not arrive in time, joint states went stale: nothing further is sent) or
`ERROR rejected: …` (envelope, busy, no fresh joint state or depth frame: nothing was sent). It
subscribes to /ocmpc/push only once it has joint states (and a depth frame with its camera, for the
start check, and the controller's action server): a push that reaches it can be executed.

A managed (lifecycle) node: only an **active** executor moves the arm. Unconfigured it takes no
pushes; inactive it answers each one `WARN not executed: executor inactive` and sends nothing;
deactivating it mid-push cancels the controller's goal (the arm stops where it is) and answers the
push `not executed: executor deactivated mid-push`; cleanup stops taking pushes. `autostart`
(default true) configures and activates it at start, and so again after a respawn; with
`autostart:=false` a lifecycle manager or `ros2 lifecycle set /push_executor configure` then
`activate` does. It listens to joint states, frames and keep-out zones in every state (the latest
of each is what a push needs once it is active).

One planner at a time: while another node than `planner` (its full name; "": whichever one node
publishes) publishes on /ocmpc/push, as DDS reports the topic's publishers, every push is answered
`ERROR rejected: /other_node also publishes on /ocmpc/push` and nothing moves, until it leaves. A
guard against mistakes (a second planner, a stray script), not against attackers: that is SROS2's.
"""

from __future__ import annotations

import time

import numpy as np
from action_msgs.msg import GoalStatus
from control_msgs.action import FollowJointTrajectory
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.action import ActionClient
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory

from ocmpc_core import image_codec, qos, topics
from ocmpc_core.envelope_parameters import KeepOutSubscription, declare_push_envelope
from ocmpc_core.image_codec import ImageDecodeError
from ocmpc_core.node_runtime import (
    CameraSubscription,
    NodeDiagnostics,
    float_range,
    push_publishers,
    run_node,
    subscribe_camera_stream,
)
from ocmpc_core.pose_messages import PushMessageError, push_from_msg
from ocmpc_core.push_answer import answer_values
from ocmpc_core.push_envelope import PushRejected
from ocmpc_core.stamps import seconds

from .joint_messages import follow_goal, joint_positions, trajectory_to_msg
from .push_execution import (
    ExecutorConfig,
    NotStarted,
    PushExecution,
    StaleWatch,
    motion_velocities,
)
from .push_path import Unreachable
from .sawyer_kinematics import JOINT_NAMES
from .start_check import StartCheckConfig, StartOnObject, StartUnknown

# the simulated cell's controller and the community Sawyer ros2_control port's (topics.py)
CONTROLLER = topics.JOINT_TRAJECTORY.rsplit("/", 1)[0]


INACTIVE = "executor inactive"


class PushExecutorNode(LifecycleNode):
    def __init__(self) -> None:
        super().__init__("push_executor")
        d, c = self.declare_parameter, ExecutorConfig()
        d("autostart", True, ParameterDescriptor(
            description="configure and activate at start (and so after a respawn); false: wait "
                        "for a lifecycle manager", read_only=True))
        d("speed_ratio", c.speed_ratio, float_range("share of the joint velocity limits", 0.05, 1))
        d("arrival_tolerance_rad", c.arrival_tolerance_rad,
          float_range("parked when every joint is this close", 1e-4, 0.2))
        d("timeout_margin_s", c.timeout_margin_s,
          float_range("time beyond the trajectory's own before giving up", 0.5, 120.0))
        d("stale_s", c.stale_s, float_range("joint states older than this are stale", 0.05, 10.0))
        d("path_tolerance_rad", c.path_tolerance_rad, float_range(
            "controller_interface action: how far a joint may stray from its path before the "
            "controller aborts the push", 0.001, 1.0))
        d("controller", CONTROLLER, ParameterDescriptor(
            description="the ros2_control trajectory controller: its "
                        "<controller>/joint_trajectory topic and "
                        "<controller>/follow_joint_trajectory action (a relative name resolves in "
                        "the node's namespace)",
            read_only=True))
        d("controller_interface", "action", ParameterDescriptor(
            description="action: FollowJointTrajectory (the controller's result decides); topic: "
                        "the controller's JointTrajectory topic (joint states decide)"))
        d("planner", "", ParameterDescriptor(
            description="the full name of the one node that may publish pushes (e.g. /planner); "
                        "while another does, pushes are rejected; '': whichever one node "
                        "publishes", read_only=True))
        d("table_z", 0.0, float_range("table top height in base (m)", -1.0, 2.0))
        s = StartCheckConfig()
        d("start_check", True, ParameterDescriptor(
            description="refuse pushes whose start lies on an object in the latest depth frame"))
        d("start_check_radius_m", s.radius_m, float_range("finger footprint (m)", 0.002, 0.1))
        d("start_check_height_m", s.height_m,
          float_range("points this high above the table are objects (m)", 0.003, 0.2))
        d("depth_max_age_s", 2.0,
          float_range("an older depth frame cannot check a start (s)", 0.1, 60.0))
        envelope = declare_push_envelope(self)
        self.keep_out = KeepOutSubscription(self)  # pushes too close to a keep-out object: refused
        p = lambda n: self.get_parameter(n).value  # noqa: E731
        check = StartCheckConfig(p("start_check_radius_m"), p("start_check_height_m")) \
            if p("start_check") else None
        config = ExecutorConfig(
            speed_ratio=p("speed_ratio"), arrival_tolerance_rad=p("arrival_tolerance_rad"),
            path_tolerance_rad=p("path_tolerance_rad"), timeout_margin_s=p("timeout_margin_s"),
            stale_s=p("stale_s"), start_check=check)
        self.interface = str(p("controller_interface"))
        if self.interface not in ("action", "topic"):
            raise ValueError(f"parameter 'controller_interface' must be action or topic, got "
                             f"'{self.interface}'")
        self.depth_max_age_s = float(p("depth_max_age_s"))
        self.planner = str(p("planner"))
        self.push_topic = topics.resolved(topics.PUSH, self.get_namespace())
        self.depth: Image | None = None  # the latest depth frame (decoded only for a push)
        self.depth_at = 0.0
        self.depth_camera = CameraSubscription(self, topics.DEPTH_INFO)
        self.execution = PushExecution(envelope, float(p("table_z")), config)
        self.q: np.ndarray | None = None
        self.q_at = 0.0  # monotonic time of the latest joint state
        self.push: PoseArray | None = None  # the push being executed
        self.parked_at: float | None = None  # ROS time the arm parked: waiting for a frame
        controller = str(p("controller")).rstrip("/")
        self.action_name = f"{controller}/follow_joint_trajectory"
        self.pub_trajectory = self.create_publisher(
            JointTrajectory, f"{controller}/joint_trajectory", qos.RELIABLE_QOS)
        self.follow = ActionClient(self, FollowJointTrajectory, self.action_name)
        self.goal_handle = None  # the running FollowJointTrajectory goal
        self.goal_seq = 0  # which push a goal's callbacks belong to
        self.pub_status = self.create_publisher(DiagnosticStatus, topics.PUSH_STATUS,
                                                qos.RELIABLE_QOS)
        self.push_subscription = None  # created by _watch once a push could be executed
        self.needs_depth = check is not None
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_joints,
                                 qos.SENSOR_QOS)
        subscribe_camera_stream(self, Image, topics.COLOR_IMAGE, self._on_frame)
        if check is not None:
            subscribe_camera_stream(self, Image, topics.DEPTH_IMAGE, self._on_depth)
        self.stale_watch = StaleWatch()
        self.configured = self.active = False  # the lifecycle state, as the callbacks set it
        self.create_timer(0.05, self._watch)
        self.answers = {"done": 0, "not executed": 0, "rejected": 0}
        self.last_answer = ""
        NodeDiagnostics(self, self._health, hardware_id="sawyer")
        needs = ["joint states"] + (["a depth frame"] if check else []) + (
            [f"the controller's {self.action_name} action"]
            if self.interface == "action" else [])
        self.get_logger().info(f"push executor started: {config}; takes pushes once it has "
                               f"{', '.join(needs)}")
        if p("autostart"):
            self.trigger_configure()
            self.trigger_activate()

    # ---- lifecycle ----------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.configured = True  # pushes are taken (answered) once they could be executed
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = True
        self.get_logger().info("push executor active: pushes move the arm")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self._stop_push("executor deactivated mid-push")
        self.get_logger().info(f"push executor inactive: pushes are answered '{INACTIVE}'")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.configured = False
        if self.push_subscription is not None:
            self.destroy_subscription(self.push_subscription)
            self.push_subscription = None
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self._stop_push("executor shut down mid-push")
        return TransitionCallbackReturn.SUCCESS

    def _stop_push(self, reason: str) -> None:
        """Stop the running push where the arm is and answer it `not executed: reason`."""
        if self.push is None:
            return
        if self.goal_handle is not None:  # the controller holds the arm on a cancel
            self.goal_handle.cancel_goal_async()
            self.goal_handle = None
        elif self.interface == "topic" and self.q is not None:  # replace it with "stay here"
            header = Header(frame_id=topics.BASE_FRAME)
            self.pub_trajectory.publish(trajectory_to_msg(
                list(JOINT_NAMES), np.array([0.2]), self.q[None], header))
        self.execution.abandon()
        self.goal_seq += 1  # whatever that goal still answers is not this push's
        self.get_logger().warning(f"push not executed: {reason}")
        self._answer(self.push, DiagnosticStatus.WARN, f"not executed: {reason}")
        self.push = self.parked_at = None

    def _health(self):
        age, stale = self._age(), self.execution.config.stale_s
        values = {"joint_state_age_s": min(age, 1e9), "executing": self.push is not None,
                  **self.answers, "last_answer": self.last_answer}
        if not self.configured:
            return DiagnosticStatus.WARN, "unconfigured (lifecycle): takes no pushes", values
        if not self.active:
            return DiagnosticStatus.WARN, f"inactive (lifecycle): pushes answered '{INACTIVE}'", \
                values
        if self.q is None:
            return DiagnosticStatus.WARN, f"waiting for {topics.JOINT_STATES}", values
        if self.interface == "action" and not self.follow.server_is_ready():
            waiting = f"waiting for the controller's {self.action_name} action"
            return DiagnosticStatus.WARN, waiting, values
        if age > stale and self.stale_watch.stale:  # as the watch judged it, not this timer
            return DiagnosticStatus.WARN, f"joint states {age:.1f} s old (stalled?)", values
        if self.push_subscription is None:
            return DiagnosticStatus.WARN, f"not taking pushes yet: waiting for " \
                f"{', '.join(self._missing())}", values
        try:
            self._one_planner()
        except PushRejected as exc:  # seen before any push is refused
            return DiagnosticStatus.ERROR, f"every push rejected: {exc}", values
        return DiagnosticStatus.OK, "executing a push" if self.push else "ready", values

    def _age(self) -> float:
        return time.monotonic() - self.q_at if self.q is not None else float("inf")

    def _on_joints(self, msg: JointState) -> None:
        try:
            self.q, self.q_at = joint_positions(msg, list(JOINT_NAMES)), time.monotonic()
        except KeyError as exc:
            self.get_logger().error(f"joint state ignored: {exc}")

    def _on_depth(self, msg: Image) -> None:
        self.depth, self.depth_at = msg, time.monotonic()

    def _latest_depth(self):
        """(depth in metres, its camera) from the latest depth frame; NotStarted saying what is
        missing."""
        if self.depth is None:
            raise NotStarted(f"no depth frame received on {topics.DEPTH_IMAGE}")
        if (age := time.monotonic() - self.depth_at) > self.depth_max_age_s:
            raise NotStarted(f"the latest depth frame is {age:.1f} s old (depth_max_age_s "
                             f"{self.depth_max_age_s})")
        if not self.depth_camera.ready:
            raise NotStarted(f"no {'; no '.join(self.depth_camera.missing())} yet")
        try:
            return image_codec.decode_depth_m(self.depth), self.depth_camera.model()
        except ImageDecodeError as exc:
            raise NotStarted(f"depth frame unreadable: {exc}") from exc

    def _on_push(self, msg: PoseArray) -> None:
        if not self.active:
            self.get_logger().warning(f"push not executed: {INACTIVE}")
            self._answer(msg, DiagnosticStatus.WARN, f"not executed: {INACTIVE}")
            return
        now, q_start = time.monotonic(), self.q
        try:
            self._one_planner()
            start, end = push_from_msg(msg, topics.BASE_FRAME)
            self.keep_out.check(start, end)
            motion = self.execution.start(start, end, q_start, self._age(), now,
                                          self._latest_depth, self.interface == "action")
        except (PushMessageError, PushRejected, NotStarted) as exc:
            self.get_logger().warning(f"push rejected: {exc}")
            self._answer(msg, DiagnosticStatus.ERROR, f"rejected: {exc}")
            return
        except (Unreachable, StartOnObject, StartUnknown) as exc:
            reason = f"unreachable: {exc}" if isinstance(exc, Unreachable) else str(exc)
            self.get_logger().warning(f"push not executed: {reason}")
            self._answer(msg, DiagnosticStatus.WARN, f"not executed: {reason}")
            return
        self.push = msg
        header = Header(frame_id=topics.BASE_FRAME)  # stamp 0: start now, in the controller's time
        trajectory = trajectory_to_msg(list(JOINT_NAMES), motion.times, motion.positions, header,
                                       motion_velocities(motion, q_start))
        if self.interface == "topic":
            self.pub_trajectory.publish(trajectory)
            return
        c = self.execution.config
        self.goal_seq += 1
        seq = self.goal_seq
        sent = self.follow.send_goal_async(follow_goal(
            trajectory, c.path_tolerance_rad, c.arrival_tolerance_rad, c.timeout_margin_s))
        sent.add_done_callback(lambda future: self._on_goal_response(seq, future))

    def _on_goal_response(self, seq: int, future) -> None:
        handle = future.result()
        if seq != self.goal_seq or self.push is None:
            return  # that push was already given up
        if not handle.accepted:
            self.execution.abandon()
            self.get_logger().warning("push not executed: the controller rejected the goal")
            self._answer(self.push, DiagnosticStatus.WARN,
                         "not executed: the controller rejected the trajectory goal")
            self.push = None
            return
        self.goal_handle = handle
        handle.get_result_async().add_done_callback(lambda f: self._on_result(seq, f))

    def _on_result(self, seq: int, future) -> None:
        if seq != self.goal_seq or self.push is None:
            return
        self.goal_handle = None
        response = future.result()
        result, status = response.result, response.status
        code, error = result.error_code, result.error_string
        if status == GoalStatus.STATUS_CANCELED:
            code, error = code or FollowJointTrajectory.Result.INVALID_GOAL, error or "canceled"
        outcome = self.execution.finish(code, error, self.q)
        if outcome == "done":
            self.parked_at = seconds(self.get_clock().now().to_msg())
            return
        self.get_logger().error(f"push not executed: {outcome}")
        self._answer(self.push, DiagnosticStatus.WARN, f"not executed: {outcome}")
        self.push = None

    def _one_planner(self) -> None:
        """PushRejected while a node other than the planner publishes pushes (DDS's view)."""
        names = push_publishers(self)
        if not self.planner:
            if len(names) > 1:
                raise PushRejected(f"{len(names)} nodes publish on {self.push_topic}: "
                                   f"{', '.join(names)} (one planner at a time)")
            return
        if others := [n for n in names if n != self.planner]:
            verb = "publishes" if len(others) == 1 else "publish"
            raise PushRejected(f"{', '.join(others)} also {verb} on {self.push_topic}")

    def _missing(self) -> list[str]:
        """What a push would need and is not here yet."""
        missing = [] if self.q is not None else ["joint states"]
        if self.needs_depth and self.depth is None:
            missing.append("a depth frame")
        elif self.needs_depth and not self.depth_camera.ready:
            missing += self.depth_camera.missing()
        if self.interface == "action" and not self.follow.server_is_ready():
            missing.append(f"the controller's {self.action_name} action")
        return missing

    def _take_pushes_when_ready(self) -> None:
        """Subscribe to /ocmpc/push once a push could be executed (joint states, and the depth
        frame the start check needs): the planner starts no episode before its pushes reach an
        executor (push_subscribers), so none is refused for a driver still being discovered."""
        if self.push_subscription is not None or not self.configured or self._missing():
            return
        self.push_subscription = self.create_subscription(PoseArray, topics.PUSH, self._on_push,
                                                          qos.RELIABLE_QOS)
        self.get_logger().info(f"push executor ready: taking pushes on {topics.PUSH}")

    def _watch(self) -> None:
        self._take_pushes_when_ready()
        if not self.stale_watch.may_judge(self._age(), self.execution.config.stale_s, self.q_at):
            return  # joint states may be waiting behind this timer: judged at the next tick
        outcome = self.execution.check(self.q, self._age(), time.monotonic())
        if outcome == "done":
            self.parked_at = seconds(self.get_clock().now().to_msg())
        elif outcome is not None:
            if self.goal_handle is not None:  # give the controller's goal up too
                self.goal_handle.cancel_goal_async()
                self.goal_handle = None
            self.goal_seq += 1  # whatever that goal still answers is not this push's
            self.get_logger().error(f"push not executed: {outcome}")
            self._answer(self.push, DiagnosticStatus.WARN, f"not executed: {outcome}")
            self.push = None

    def _on_frame(self, msg: Image) -> None:
        if self.parked_at is not None and seconds(msg.header.stamp) > self.parked_at:
            self._answer(self.push, DiagnosticStatus.OK, "done", msg.header.stamp)
            self.push = self.parked_at = None

    def _answer(self, push: PoseArray, level: bytes, message: str, frame_stamp=None) -> None:
        outcome = {DiagnosticStatus.OK: "done", DiagnosticStatus.WARN: "not executed"}.get(
            level, "rejected")
        self.answers[outcome] += 1
        self.last_answer = message
        values = answer_values(push.header.stamp, frame_stamp)
        self.pub_status.publish(DiagnosticStatus(level=level, name="push_executor/push",
                                                 message=message, hardware_id="sawyer",
                                                 values=values))


def main(args=None) -> int:
    return run_node(PushExecutorNode, "push_executor", args)


if __name__ == "__main__":
    raise SystemExit(main())
