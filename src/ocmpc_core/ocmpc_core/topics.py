"""Topic names and frames of the ocmpc graph (their QoS: `qos`): the one place nodes and tests read
them from; no rclpy here.

Names are relative (`ocmpc/push`), so they resolve in each node's namespace: a graph started
with `__ns:=/cell_a` talks on `/cell_a/ocmpc/push` and only to itself, and in the root namespace
every name is the `/ocmpc/push` the docs show. `/diagnostics` stays absolute (one per system, as
ROS 2 tools expect). `tf_static` is relative too, as nav2 remaps it for several robots: in the root
namespace it is the `/tf_static` every TF tool reads, and two namespaced cells with the same frame
names keep separate trees. Positions on topics are metres in the robot `base` frame (REP 103);
PoseArray index = object id.
"""

from __future__ import annotations

BASE_FRAME = "base"
CAMERA_LINK_FRAME = "camera_link"  # the camera's body (REP 103); the calibration poses it in base
CAMERA_FRAME = "camera_color_optical_frame"  # the colour image's frame_id (z forward, y down)

COLOR_IMAGE = "camera/color/image_raw"  # sensor_msgs/Image rgb8
COLOR_INFO = "camera/color/camera_info"  # sensor_msgs/CameraInfo
# sensor_msgs/Image 16UC1 millimetres or 32FC1 metres, registered to colour
DEPTH_IMAGE = "camera/depth/image_raw"
DEPTH_INFO = "camera/depth/camera_info"
# tf2_msgs/TFMessage, latched: static frames (the camera's calibration: base -> camera_link ->
# optical frame), as tf2's StaticTransformBroadcaster publishes them
TF_STATIC = "tf_static"

PUSH = "ocmpc/push"  # geometry_msgs/PoseArray [start, end] in `base`
PUSH_STATUS = "ocmpc/push/status"  # diagnostic_msgs/DiagnosticStatus: OK done / ERROR rejected
# geometry_msgs/PoseArray (latched, `base`): where the objects the finger must not touch are, from
# the planner's estimate before each push; executors refuse a push within keep_out_radius_m
KEEP_OUT = "ocmpc/keep_out"
GOAL_IMAGE = "ocmpc/goal_image"  # sensor_msgs/Image: what the user wants the table to look like

# geometry_msgs/PoseArray: centres by object id (NaN: unseen)
DETECTED_OBJECTS = "ocmpc/objects/detected"
# geometry_msgs/PoseArray: goal centres in the same id order, latched
GOAL_OBJECTS = "ocmpc/goal/objects"
# sensor_msgs/Image rgb8 + CameraInfo: the models' view (`ModelView`) of every colour frame and of
# the goal image (latched), same stamps, cut once by segmentation; tracker and planner work on
# these small images instead of each receiving and cutting Kinect frames
VIEW_IMAGE = "ocmpc/view/image_raw"
VIEW_INFO = "ocmpc/view/camera_info"
GOAL_VIEW_IMAGE = "ocmpc/goal/view_image"
# sensor_msgs/Image rgb8, latched: the goal match drawn on the current view (segmentation)
GOAL_MATCH_IMAGE = "ocmpc/goal/match_image"
GOAL_IMAGE_REPUBLISH = "ocmpc/goal_image/republish"  # std_srvs/Trigger: publish the goal again
TRACKED_OBJECTS = "ocmpc/objects/tracked"  # geometry_msgs/PoseArray: the tracker's estimate
PREDICTED_OBJECTS = "ocmpc/objects/predicted"  # geometry_msgs/PoseArray: the planner's prediction
PLAN_MARKERS = "ocmpc/plan/markers"  # visualization_msgs/MarkerArray for RViz
DIAGNOSTICS = "/diagnostics"  # diagnostic_msgs/DiagnosticArray: every node's health, ~2 Hz
PLANNER_STATUS = "ocmpc/planner/status"  # diagnostic_msgs/DiagnosticStatus: step, distance, state
PERCEPTION_STATUS = "ocmpc/perception/status"  # diagnostic_msgs/DiagnosticStatus
PERCEPTION_RESET = "ocmpc/perception/reset"  # std_srvs/Trigger: forget object ids
TRACKER_RESET = "ocmpc/tracker/reset"  # std_srvs/Trigger: start tracking again
# diagnostic_msgs/DiagnosticStatus of the data-collection nodes (pushes sent, videos written)
RANDOM_PUSHER_STATUS = "ocmpc/random_pusher/status"
RECORDER_STATUS = "ocmpc/recorder/status"
RECORDER_FRAMES_KEY = "frames"  # push_recorder status value: complete frames seen (> 0: ready)
SCENE_KEY = "scene"  # random_pusher status value: table resets so far (a change ends a video)

SIM_OBJECT_POSES = "sim/object_poses"  # geometry_msgs/PoseArray ground truth, evaluation only
# geometry_msgs/PoseArray (latched): where the goal publisher put the objects of its goal image
SIM_GOAL_POSES = "sim/goal_poses"
SIM_RESET = "sim/reset"  # std_srvs/Trigger
SIM_ARM_STATUS = "sim/arm/status"  # diagnostic_msgs/DiagnosticStatus: trajectories, link contacts
# The Sawyer behind ros2_control (the community port's JointTrajectoryController on right_j0..j6)
JOINT_TRAJECTORY = "joint_trajectory_controller/joint_trajectory"  # trajectory_msgs
# control_msgs/action/FollowJointTrajectory: the same controller's action (tolerances, results)
FOLLOW_JOINT_TRAJECTORY = "joint_trajectory_controller/follow_joint_trajectory"
JOINT_STATES = "joint_states"  # sensor_msgs/JointState

# Every topic of the graph: its message type and whether it is latched. A recorder subscribes to
# these before their publishers exist (a push published right after the planner starts is not
# lost to discovery).
GRAPH_TOPICS: dict[str, tuple[str, bool]] = {
    COLOR_IMAGE: ("sensor_msgs/msg/Image", False),
    COLOR_INFO: ("sensor_msgs/msg/CameraInfo", False),
    DEPTH_IMAGE: ("sensor_msgs/msg/Image", False),
    DEPTH_INFO: ("sensor_msgs/msg/CameraInfo", False),
    TF_STATIC: ("tf2_msgs/msg/TFMessage", True),
    PUSH: ("geometry_msgs/msg/PoseArray", False),
    PUSH_STATUS: ("diagnostic_msgs/msg/DiagnosticStatus", False),
    KEEP_OUT: ("geometry_msgs/msg/PoseArray", True),
    GOAL_IMAGE: ("sensor_msgs/msg/Image", True),
    DETECTED_OBJECTS: ("geometry_msgs/msg/PoseArray", False),
    GOAL_OBJECTS: ("geometry_msgs/msg/PoseArray", True),
    VIEW_IMAGE: ("sensor_msgs/msg/Image", False),
    VIEW_INFO: ("sensor_msgs/msg/CameraInfo", False),
    GOAL_VIEW_IMAGE: ("sensor_msgs/msg/Image", True),
    GOAL_MATCH_IMAGE: ("sensor_msgs/msg/Image", True),
    TRACKED_OBJECTS: ("geometry_msgs/msg/PoseArray", False),
    PREDICTED_OBJECTS: ("geometry_msgs/msg/PoseArray", False),
    PLAN_MARKERS: ("visualization_msgs/msg/MarkerArray", False),
    PLANNER_STATUS: ("diagnostic_msgs/msg/DiagnosticStatus", False),
    DIAGNOSTICS: ("diagnostic_msgs/msg/DiagnosticArray", False),
    PERCEPTION_STATUS: ("diagnostic_msgs/msg/DiagnosticStatus", False),
    RANDOM_PUSHER_STATUS: ("diagnostic_msgs/msg/DiagnosticStatus", False),
    RECORDER_STATUS: ("diagnostic_msgs/msg/DiagnosticStatus", False),
    SIM_OBJECT_POSES: ("geometry_msgs/msg/PoseArray", False),
    SIM_ARM_STATUS: ("diagnostic_msgs/msg/DiagnosticStatus", False),
    JOINT_TRAJECTORY: ("trajectory_msgs/msg/JointTrajectory", False),
    JOINT_STATES: ("sensor_msgs/msg/JointState", False),
}


def resolved(name: str, namespace: str = "/") -> str:
    """The full name a relative graph name has in `namespace` (what a bag, `ros2 topic list` or
    a probe in another namespace sees): resolved("ocmpc/push", "/cell_a") -> /cell_a/ocmpc/push."""
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"
