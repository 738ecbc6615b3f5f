"""`ros2 run ocmpc_sim_bridge goal_publisher`: publish a goal image the simulated cell renders.

Rebuilds the bridge's first scene from the same `seed`, `n_objects` and `shapes` (the cell is
deterministic), draws a goal configuration with each object `goal_distance_m` away, and
publishes what the camera (the bridge's `camera` preset and `noise`, with `goal_lighting` as a
brightness change between the goal photo and the scene) would see there on /ocmpc/goal_image
every `period_s` (late subscribers get it too). The goal poses go to /sim/goal_poses for
evaluation. A real user publishes a photo of the arranged table instead.
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from ocmpc_core import image_codec, qos, topics
from ocmpc_core.node_runtime import NodeDiagnostics, float_range, int_range, run_node
from ocmpc_core.pose_messages import poses_to_msg

from .camera_parameters import declare_camera_parameters, read_camera_parameters
from .cell_scene import SHAPES
from .push_cell import PushCell

SIM_GOAL_POSES = topics.SIM_GOAL_POSES  # where the goal's objects are (ground truth)


class GoalPublisherNode(Node):
    def __init__(self) -> None:
        super().__init__("goal_publisher")
        self.declare_parameter("seed", 0, int_range("the bridge's scene seed", 0, 2**31 - 1))
        self.declare_parameter("n_objects", 2, int_range("objects on the table", 1, 4))
        self.declare_parameter(
            "shapes",
            "l",
            ParameterDescriptor(description=f"as the bridge's ({', '.join(SHAPES)})"),
        )
        declare_camera_parameters(self)
        self.declare_parameter(
            "goal_lighting",
            1.0,
            float_range("brightness of the goal photo vs the scene", 0.3, 2.0),
        )
        self.declare_parameter(
            "goal_distance_m", 0.1, float_range("how far each object's goal is", 0.0, 1.0)
        )
        self.declare_parameter("goal_seed", 0, int_range("seed of the goal draw", 0, 2**31 - 1))
        self.declare_parameter("period_s", 1.0, float_range("re-publish period", 0.05, 60.0))
        p = lambda n: self.get_parameter(n).value  # noqa: E731
        shapes = tuple(s.strip() for s in str(p("shapes")).split(",") if s.strip())
        camera = read_camera_parameters(self)
        cell = PushCell(camera.cell_config())
        try:
            cell.reset(int(p("seed")), int(p("n_objects")), shapes)
            goal = cell.goal_poses(
                np.random.default_rng(int(p("goal_seed"))), float(p("goal_distance_m"))
            )
            rng = np.random.default_rng(int(p("goal_seed")) + 1)
            rgb, _ = camera.sensor_frame(
                cell.goal_image(goal), None, rng, float(p("goal_lighting"))
            )
            z = [cell.config.table_z + o.height / 2 for o in cell.objects]
        finally:
            cell.close()
        self.image = image_codec.encode(rgb, "rgb8", Header(frame_id=topics.CAMERA_FRAME))
        self.poses = poses_to_msg(
            np.column_stack([goal[:, :2], z]), goal[:, 2], Header(frame_id=topics.BASE_FRAME)
        )
        self.pub = self.create_publisher(Image, topics.GOAL_IMAGE, qos.LATCHED_QOS)
        self.pub_poses = self.create_publisher(PoseArray, SIM_GOAL_POSES, qos.LATCHED_QOS)
        self.create_timer(float(p("period_s")), self._publish)
        NodeDiagnostics(self, lambda: (DiagnosticStatus.OK, "publishing the goal image",
                                        {"objects": len(self.poses.poses)}), hardware_id="mujoco")
        self._publish()
        self.get_logger().info(
            f"goal image published: {len(goal)} object(s), {p('goal_distance_m')} m away each"
        )

    def _publish(self) -> None:
        stamp = self.get_clock().now().to_msg()
        self.image.header.stamp = self.poses.header.stamp = stamp
        self.pub.publish(self.image)
        self.pub_poses.publish(self.poses)


def main(args=None) -> int:
    return run_node(GoalPublisherNode, "goal_publisher", args)


if __name__ == "__main__":
    raise SystemExit(main())
