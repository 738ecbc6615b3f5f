"""`ros2 run ocmpc_sim_bridge sim_bridge`: the MuJoCo cell behind the same topics as Kinect +
Sawyer.

Publishes colour, depth and camera info (sensor-data QoS) after every reset and push and at
`publish_rate_hz` in between, as the `camera` preset (Kinect V2 qhd by default) with `noise`
(`kinect2` by default: fresh sensor noise on every frame, and extrinsics that are off by a
calibration error) with the camera's frames on /tf_static (base -> camera_link ->
camera_color_optical_frame, as a calibration and a camera driver publish them); executes pushes
from /ocmpc/push through the shared push envelope and answers each one on /ocmpc/push/status (a
rejected push is logged and answered, nothing moves); /sim/object_poses carries the ground truth
for evaluation only; /sim/reset draws a new scene.

`robot:=sawyer` puts the Sawyer arm in the cell instead of the floating finger and makes the bridge
the robot behind a ros2_control-style interface: it follows each JointTrajectory on
/joint_trajectory_controller/joint_trajectory through the physics in real time (a trajectory that
breaks a joint limit is logged and refused, nothing moves), publishes /joint_states at
`joint_state_rate_hz`, and reports trajectories and arm-link contacts on /sim/arm/status; pushes on
/ocmpc/push are then the push executor's to answer. The arm's physics and joint states run on a
`RealTimeLoop` thread, so they keep time while a Kinect-size frame renders on the executor's thread
(from a snapshot of the world, stamped when it was taken); one lock guards the world. (The finger's
frames are stamped when ready: its world is at rest between pushes.)
"""

from __future__ import annotations

import threading

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage
from trajectory_msgs.msg import JointTrajectory

from ocmpc_core import image_codec, qos, topics
from ocmpc_core.camera_model import T_LINK_OPTICAL
from ocmpc_core.envelope_parameters import KeepOutSubscription, declare_push_envelope
from ocmpc_core.node_runtime import (
    NodeDiagnostics,
    float_range,
    int_range,
    run_node,
)
from ocmpc_core.pose_messages import (
    PushMessageError,
    poses_to_msg,
    push_from_msg,
    transform_stamped,
)
from ocmpc_core.push_answer import answer_values
from ocmpc_core.push_envelope import PushRejected
from ocmpc_sawyer.joint_messages import joint_state_msg, trajectory_from_msg
from ocmpc_sawyer.joint_trajectory import TrajectoryRejected
from ocmpc_sawyer.sawyer_kinematics import JOINT_NAMES

from .camera_parameters import declare_camera_parameters, read_camera_parameters
from .cell_scene import SHAPES
from .push_cell import CellConfig, PushCell
from .realtime_loop import RealTimeLoop
from .trajectory_action_server import ControllerDefaults, SimController


class SimBridgeNode(Node):
    def __init__(self) -> None:
        super().__init__("sim_bridge")
        self.declare_parameter(
            "seed", 0, int_range("scene seed; reset k uses seed + k", 0, 2**31 - 1)
        )
        self.declare_parameter("n_objects", 2, int_range("objects on the table", 1, 4))
        self.declare_parameter(
            "shapes",
            "l",
            ParameterDescriptor(
                description=f"comma-separated shapes drawn per object, from {', '.join(SHAPES)}"
            ),
        )
        declare_camera_parameters(self)
        self.declare_parameter(
            "publish_rate_hz",
            2.0,
            float_range("re-publish the latest frame this often (0: only on change)", 0.0, 30.0),
        )
        self.declare_parameter("robot", "finger", ParameterDescriptor(
            description="finger (a floating finger executes /ocmpc/push) or sawyer (the arm, "
                        "driven by joint trajectories)"))
        self.declare_parameter("joint_state_rate_hz", 100.0, float_range(
            "robot:=sawyer: /joint_states rate; the physics advances in these ticks", 10.0, 500.0))
        self.declare_parameter("fault_ignore_pushes", False, ParameterDescriptor(
            description="fault injection for tests: answer every push 'done' and move nothing"))
        self.declare_parameter("fault_reject_trajectories", False, ParameterDescriptor(
            description="fault injection for tests (robot:=sawyer): refuse every trajectory"))
        # the fault switches are read at each use: settable while the bridge runs (the soak)
        self.runtime_parameters = {n: lambda _value: None
                                   for n in ("fault_ignore_pushes", "fault_reject_trajectories")}
        d = ControllerDefaults()
        self.declare_parameter("controller_path_tolerance_rad", d.path_rad, float_range(
            "robot:=sawyer, FollowJointTrajectory: path tolerance of a goal that gives none "
            "(0: not checked)", 0.0, 3.0))
        self.declare_parameter("controller_goal_tolerance_rad", d.goal_rad, float_range(
            "robot:=sawyer: goal tolerance of a goal that gives none (0: not checked)", 0.0, 3.0))
        self.declare_parameter("controller_goal_time_s", d.goal_time_s, float_range(
            "robot:=sawyer: goal time tolerance of a goal that gives none (0: no limit)",
            0.0, 600.0))
        envelope = declare_push_envelope(self)
        self.keep_out = KeepOutSubscription(self)  # pushes too close to a keep-out object: refused

        p = lambda name: self.get_parameter(name).value  # noqa: E731 - local accessor
        shapes = tuple(s.strip() for s in str(p("shapes")).split(",") if s.strip())
        unknown = [s for s in shapes if s not in SHAPES]
        if unknown or not shapes:
            raise ValueError(
                f"parameter 'shapes' has unknown shapes {unknown} (known: {', '.join(SHAPES)})"
            )
        self._shapes = shapes
        self._camera = read_camera_parameters(self)
        robot = str(p("robot"))
        self._cell = PushCell(self._camera.cell_config(CellConfig(envelope=envelope,
                                                                  robot=robot)))
        self._rng = np.random.default_rng(int(p("seed")))
        self._resets = 0
        self._world = threading.Lock()  # the cell's MuJoCo state: the arm's thread and this one
        self._loop: RealTimeLoop | None = None
        self._frame_wanted = threading.Event()  # the arm's thread asks this one for a frame
        self._arm_counts: dict[str, int] = {}  # robot:=sawyer
        self._controller: SimController | None = None

        self._pub_rgb = self.create_publisher(Image, topics.COLOR_IMAGE, qos.SENSOR_QOS)
        self._pub_depth = self.create_publisher(Image, topics.DEPTH_IMAGE, qos.SENSOR_QOS)
        self._pub_info = self.create_publisher(CameraInfo, topics.COLOR_INFO, qos.SENSOR_QOS)
        self._pub_depth_info = self.create_publisher(
            CameraInfo, topics.DEPTH_INFO, qos.SENSOR_QOS
        )
        self._pub_tf_static = self.create_publisher(TFMessage, topics.TF_STATIC,
                                                    qos.TF_STATIC_QOS)
        self._pub_truth = self.create_publisher(
            PoseArray, topics.SIM_OBJECT_POSES, qos.RELIABLE_QOS
        )
        self._pub_status = self.create_publisher(
            DiagnosticStatus, topics.PUSH_STATUS, qos.RELIABLE_QOS
        )
        if robot == "finger":  # (the arm itself is built with the scene, below)
            self.create_subscription(PoseArray, topics.PUSH, self._on_push, qos.RELIABLE_QOS)
        else:
            self._arm_counts = {"trajectories": 0, "rejected": 0, "link_contacts": 0}
            self._pub_joints = self.create_publisher(JointState, topics.JOINT_STATES,
                                                     qos.SENSOR_QOS)
            self._pub_arm = self.create_publisher(DiagnosticStatus, topics.SIM_ARM_STATUS,
                                                  qos.RELIABLE_QOS)
            self.create_subscription(JointTrajectory, topics.JOINT_TRAJECTORY,
                                     self._on_trajectory, qos.RELIABLE_QOS)
            self._controller = SimController(self, self._cell, self._world, ControllerDefaults(
                float(p("controller_path_tolerance_rad")),
                float(p("controller_goal_tolerance_rad")), float(p("controller_goal_time_s"))),
                lambda: bool(self.get_parameter("fault_reject_trajectories").value),
                self._arm_counts)
            self._tick_s = 1.0 / float(p("joint_state_rate_hz"))
            self._owed_s = 0.0  # wall time not yet simulated (less than one physics step)
            self.create_timer(0.02, self._serve_frame_request)
        self.create_service(Trigger, topics.SIM_RESET, self._on_reset)
        NodeDiagnostics(self, lambda: (
            DiagnosticStatus.OK, f"simulating the cell (seed {self._cell.seed})",
            {"objects": len(self._cell.objects), **self._arm_counts,
             **(self._controller.counts if self._controller else {})}), hardware_id="mujoco")
        self._frame_msgs: tuple = ()
        self._reset_scene()
        self._publish_static_frames()
        if robot == "sawyer":
            self._loop = RealTimeLoop(self._tick_s, self._arm_tick, self._arm_tick_failed).start()
        rate = float(p("publish_rate_hz"))
        if rate > 0:  # the finger's world is at rest between pushes: re-stamp the last render;
            # the arm moves in real time: render what is there now, as a live camera would
            live = self._render_and_publish if robot == "sawyer" else self._publish_frame
            self.create_timer(1.0 / rate, live)
        self.get_logger().info(
            f"sim cell ready: {len(self._cell.objects)} object(s) {self._shapes}, "
            f"{self._cell.camera.width}x{self._cell.camera.height} px ({self._camera.camera}, "
            "noise "
            f"{self._camera.noise_name}, depth {self._camera.depth_encoding}), seed "
            f"{self._cell.seed}"
        )

    # ---- world events -------------------------------------------------------------------------
    def _reset_scene(self) -> None:
        seed = int(self.get_parameter("seed").value) + self._resets
        self._resets += 1
        with self._world:
            self._cell.reset(seed, int(self.get_parameter("n_objects").value), self._shapes)
        self._render_and_publish()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            self._reset_scene()
        except (ValueError, RuntimeError) as exc:
            self.get_logger().error(f"reset failed: {exc}")
            response.success, response.message = False, str(exc)
            return response
        response.success = True
        response.message = f"seed {self._cell.seed}, {len(self._cell.objects)} object(s)"
        return response

    def _on_push(self, msg: PoseArray) -> None:
        try:
            start, end = push_from_msg(msg, topics.BASE_FRAME)
            self.keep_out.check(start, end)
            if self.get_parameter("fault_ignore_pushes").value:  # a lying executor (tests)
                self._answer(msg, DiagnosticStatus.OK, "done", self._publish_frame())
                return
            outcome = self._cell.push(start, end)
        except (PushMessageError, PushRejected) as exc:
            self.get_logger().warning(f"push rejected: {exc}")
            self._answer(msg, DiagnosticStatus.ERROR, f"rejected: {exc}", None)
            return
        stamp = self._render_and_publish()
        if outcome.executed:
            self._answer(msg, DiagnosticStatus.OK, "done", stamp)
        else:
            self.get_logger().warning(f"push not executed: {outcome.reason}")
            self._answer(msg, DiagnosticStatus.WARN, f"not executed: {outcome.reason}", stamp)

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            names, times, positions = trajectory_from_msg(msg)
            if self.get_parameter("fault_reject_trajectories").value:
                raise TrajectoryRejected("fault injection: every trajectory is refused")
            with self._world:  # replaces a running one, as the JTC does
                self._cell.arm.begin(times, positions, names=names)
            self._controller.preempt("preempted by a trajectory on the controller's topic")
        except (TrajectoryRejected, ValueError) as exc:
            self._arm_counts["rejected"] += 1
            self.get_logger().warning(f"trajectory rejected: {exc}")
            self._arm_report(DiagnosticStatus.ERROR, f"trajectory rejected: {exc}")
            return
        self._arm_counts["trajectories"] += 1

    def _arm_tick(self, dt_s: float) -> None:
        """One tick of the robot (its own thread): the physics along the active trajectory for
        the wall time since the last tick, then the joint states."""
        with self._world:
            arm, timestep = self._cell.arm, self._cell.model.opt.timestep
            contacts, done = 0, False
            if arm.active is not None:
                self._owed_s += dt_s
                steps = int(self._owed_s / timestep)
                self._owed_s -= steps * timestep
                if steps and arm.advance(steps * timestep):
                    contacts, done = arm.execution.link_contacts, True
                    self._cell.settle()
            else:
                self._owed_s = 0.0
            q, v = arm.q(), self._cell.data.qvel[arm.dofs].copy()
            self._controller.tick(dt_s, q)
        if done:
            self._arm_counts["link_contacts"] += contacts
            if contacts:
                self.get_logger().warning(
                    f"arm links touched the table or an object in {contacts} simulation steps")
            self._frame_wanted.set()  # the settled world, rendered on the executor's thread
            self._arm_report(DiagnosticStatus.OK, "trajectory done")
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=topics.BASE_FRAME)
        self._pub_joints.publish(joint_state_msg(list(JOINT_NAMES), q, v, header))

    def _arm_tick_failed(self, exc: BaseException) -> None:
        self.get_logger().error(f"arm tick failed: {type(exc).__name__}: {exc}")

    def _serve_frame_request(self) -> None:
        self._controller.serve()  # goal feedback and ends: rclpy goal handles live here
        if self._frame_wanted.is_set():
            self._frame_wanted.clear()
            self._render_and_publish()

    def _arm_report(self, level: bytes, message: str) -> None:
        self._pub_arm.publish(DiagnosticStatus(
            level=level, name="sim_bridge/arm", message=message, hardware_id="mujoco_sawyer",
            values=[KeyValue(key=k, value=str(v)) for k, v in self._arm_counts.items()]))

    def _answer(self, push: PoseArray, level: bytes, message: str, frame_stamp) -> None:
        values = answer_values(push.header.stamp, frame_stamp)
        self._pub_status.publish(
            DiagnosticStatus(
                level=level,
                name="sim_bridge/push",
                message=message,
                hardware_id="mujoco_push_cell",
                values=values,
            )
        )

    # ---- publishing ---------------------------------------------------------------------------
    def _render_and_publish(self):
        """Render the world as it is now and publish it. With the arm, whose world goes on moving
        on its own thread while a frame renders, from a snapshot stamped when it was taken (a frame
        stamped after the arm parked then shows the world after it parked); the finger's world is
        at rest between pushes: stamped when the frame is ready, as a Kinect driver stamps
        frames on arrival."""
        with self._world:
            world = self._cell.snapshot()
            taken = self.get_clock().now().to_msg() if self._loop is not None else None
            states = self._cell.object_states()
        self._frame = self._cell.render(depth=True, segmentation=False, of=world)
        self._truth = (np.array([[*s.xy, s.z] for s in states]), np.array([s.yaw for s in states]))
        return self._publish_frame(taken)

    def _publish_frame(self, stamp=None):
        """The latest render with fresh sensor noise, stamped `stamp` (default: now)."""
        header = Header(stamp=stamp or self.get_clock().now().to_msg(),
                        frame_id=topics.CAMERA_FRAME)
        rgb, depth = self._camera.sensor_frame(self._frame.rgb, self._frame.depth, self._rng)
        info = CameraInfo(header=header, **self._cell.camera.camera_info_fields())
        self._pub_rgb.publish(image_codec.encode(rgb, "rgb8", header))
        self._pub_depth.publish(image_codec.encode(depth, self._camera.depth_encoding, header))
        self._pub_info.publish(info)
        self._pub_depth_info.publish(info)
        base = Header(stamp=header.stamp, frame_id=topics.BASE_FRAME)
        self._pub_truth.publish(poses_to_msg(*self._truth, base))
        return header.stamp

    def _publish_static_frames(self) -> None:
        """The camera on /tf_static as a real cell has it: the calibration (base -> camera_link,
        off by the preset's extrinsics error) and the driver's camera_link -> optical frame."""
        T_base_optical = self._camera.told_extrinsics(self._cell.camera.T_base_camera)
        stamp = self.get_clock().now().to_msg()
        self._pub_tf_static.publish(TFMessage(transforms=[
            transform_stamped(topics.BASE_FRAME, topics.CAMERA_LINK_FRAME,
                              T_base_optical @ np.linalg.inv(T_LINK_OPTICAL), stamp),
            transform_stamped(topics.CAMERA_LINK_FRAME, topics.CAMERA_FRAME, T_LINK_OPTICAL,
                              stamp),
        ]))

    def destroy_node(self) -> None:
        if self._loop is not None:
            self._loop.stop()
        self._cell.close()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(SimBridgeNode, "sim_bridge", args)


if __name__ == "__main__":
    raise SystemExit(main())
