"""Issue 7's fuzz table, over real DDS against the running nodes: bad images, invalid depth, an
empty table, a goal that does not match the scene, and parameter ranges. Each case asserts the node
says why (status or log), and that it keeps serving (the bridge's own frames keep being
processed).
"""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, ListParameters, SetParameters
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from ocmpc_bringup.process_graph import ProcessGraph
from ocmpc_core import image_codec, qos, topics
from ocmpc_core.pose_messages import msg_to_poses, poses_to_msg

from ros_probe import FAST_CAMERA, Probe, isolated_test_env

pytestmark = [pytest.mark.graph, pytest.mark.xdist_group("robustness_graph")]  # one graph
SEED = 11
NODES = ("sim_bridge", "segmentation", "tracker", "planner")
_stamp = [2_000_000_000]


def _next_stamp():
    """Stamps far from the bridge's (wall clock), one per injected frame pair."""
    _stamp[0] += 1
    from builtin_interfaces.msg import Time

    return Time(sec=_stamp[0], nanosec=0)


def _raw(encoding, height, width, step, data, stamp):
    return Image(
        header=Header(stamp=stamp, frame_id=topics.CAMERA_FRAME),
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=step,
        data=data,
    )


@pytest.fixture(scope="module")
def graph(tmp_path_factory, cell):
    env = isolated_test_env()
    g = ProcessGraph(tmp_path_factory.mktemp("robustness_logs"), env)
    g.start(
        "sim_bridge",
        "ocmpc_sim_bridge",
        "sim_bridge",
        ros_args=FAST_CAMERA
        + ["-p", f"seed:={SEED}", "-p", "n_objects:=3", "-p", "publish_rate_hz:=5.0"],
    )
    g.start("segmentation", "ocmpc_perception", "segmentation", ros_args=["-p", "method:=depth"])
    g.start("tracker", "ocmpc_perception", "tracker")
    g.start("planner", "ocmpc_planner", "planner", ros_args=["-p", "compile:=false"])
    probe = Probe(g.domain_id)
    probe.watch_all(
        [
            (PoseArray, topics.DETECTED_OBJECTS, qos.RELIABLE_QOS),
            (PoseArray, topics.TRACKED_OBJECTS, qos.RELIABLE_QOS),
            (PoseArray, topics.SIM_OBJECT_POSES, qos.RELIABLE_QOS),
            (PoseArray, topics.PUSH, qos.RELIABLE_QOS),
            (DiagnosticStatus, topics.PERCEPTION_STATUS, qos.RELIABLE_QOS),
            (DiagnosticStatus, topics.PLANNER_STATUS, qos.RELIABLE_QOS),
        ]
    )
    probe.color_pub = probe.node.create_publisher(Image, topics.COLOR_IMAGE, qos.RELIABLE_QOS)
    probe.depth_pub = probe.node.create_publisher(Image, topics.DEPTH_IMAGE, qos.RELIABLE_QOS)
    probe.goal_pub = probe.node.create_publisher(Image, topics.GOAL_IMAGE, qos.RELIABLE_QOS)
    probe.goal_objects_pub = probe.node.create_publisher(
        PoseArray, topics.GOAL_OBJECTS, qos.LATCHED_QOS
    )
    cell.reset(
        seed=SEED, n_objects=3
    )  # the bridge's scene, reproduced here to render injected frames
    probe.frame = cell.render()
    probe.truth = cell.poses()
    probe.empty = cell.render_configuration(
        np.array([[-10.0 - 2 * k, 0.0, 0.0] for k in range(3)])
    )
    logs = lambda: "\n".join(f"--- {n}\n{g.log(n)[-1500:]}" for n in g.procs)  # noqa: E731
    try:
        probe.spin_until(
            lambda: {topics.TRACKED_OBJECTS, topics.DETECTED_OBJECTS} <= set(probe.latest),
            90,
            "detected and tracked objects:\n" + logs(),
        )
        probe.spin_until(
            # camera frames go to segmentation only (tracker and planner take its views)
            lambda: min(pub.get_subscription_count() for pub in (
                probe.color_pub, probe.depth_pub, probe.goal_pub)) >= 1, 20, "image subscribers"
        )
        yield g, probe, logs
    finally:
        probe.close()
        codes = g.stop_all()
        assert all(c == 0 for c in codes.values()), f"{codes}\n{logs()}"


def _inject(probe, colour: Image, depth: Image) -> None:
    probe.depth_pub.publish(depth)
    probe.color_pub.publish(colour)


def _wait_status(
    probe,
    start: int,
    text: str,
    topic=topics.PERCEPTION_STATUS,
    timeout_s: float = 15.0,
    logs=None,
):
    return probe.spin_until(
        lambda: next((s for s in probe.history.get(topic, [])[start:] if text in s.message), None),
        timeout_s,
        f"a status containing {text!r}" + (f"\n{logs()}" if logs else ""),
    )


def _keeps_serving(g, probe, logs) -> None:
    """The bridge's frames are still turned into detections and tracked estimates; no node died."""
    n_det, n_trk = (
        len(probe.history.get(topics.DETECTED_OBJECTS, [])),
        len(probe.history.get(topics.TRACKED_OBJECTS, [])),
    )
    probe.spin_until(
        lambda: (
            len(probe.history[topics.DETECTED_OBJECTS]) > n_det + 1
            and len(probe.history[topics.TRACKED_OBJECTS]) > n_trk + 1
        ),
        20,
        "detections to go on:\n" + logs(),
    )
    assert all(p.poll() is None for p in g.procs.values()), logs()


@pytest.mark.parametrize(
    "case, reason",
    [
        (
            lambda s: _raw("yuv422", 128, 128, 256, bytes(128 * 256), s),
            "unsupported encoding 'yuv422'",
        ),
        (lambda s: _raw("32FC1", 128, 128, 512, bytes(128 * 512), s), "expected a colour image"),
        (lambda s: _raw("rgb8", 128, 128, 200, bytes(128 * 200), s), "step 200 is smaller"),
        (lambda s: _raw("rgb8", 128, 128, 384, bytes(1000), s), "1000 bytes"),
        (lambda s: _raw("rgb8", 0, 0, 0, b"", s), "zero-size"),
    ],
)
def test_bad_colour_frames_are_rejected_with_the_reason(graph, case, reason):
    g, probe, logs = graph
    n = len(probe.history.get(topics.PERCEPTION_STATUS, []))
    stamp = _next_stamp()
    _inject(
        probe, case(stamp), image_codec.encode(probe.frame.depth, "32FC1", Header(stamp=stamp))
    )
    status = _wait_status(probe, n, "colour frame rejected")
    assert reason in status.message and status.level == DiagnosticStatus.ERROR
    probe.spin_until(
        lambda: reason in g.log("segmentation"), 10, "the reason in the log"
    )  # logged as well
    _keeps_serving(g, probe, logs)


def test_bad_depth_frame_is_rejected_and_the_colour_frame_skipped(graph):
    g, probe, logs = graph
    n = len(probe.history.get(topics.PERCEPTION_STATUS, []))
    stamp = _next_stamp()
    _inject(
        probe,
        image_codec.encode(probe.frame.rgb, "rgb8", Header(stamp=stamp)),
        _raw("32FC1", 128, 128, 512, bytes(77), stamp),
    )
    assert "77 bytes" in _wait_status(probe, n, "depth frame rejected").message
    _keeps_serving(g, probe, logs)


@pytest.mark.parametrize("encoding", ["32FC1", "16UC1"])
def test_invalid_depth_pixels_are_ignored_and_centres_stay_finite(graph, encoding):
    """REP 117: NaN / 0 (and +-inf for float) mean no reading; 30 % of the pixels are made
    invalid.
    """
    g, probe, logs = graph
    depth = probe.frame.depth.copy()
    rng = np.random.default_rng(0)
    bad = rng.random(depth.shape) < 0.3
    if encoding == "32FC1":
        depth[bad] = rng.choice(
            np.array([np.nan, 0.0, np.inf, -np.inf], np.float32), int(bad.sum())
        )
        depth_msg = image_codec.encode(depth, "32FC1")
    else:
        mm = np.round(depth * 1000).astype(np.uint16)
        mm[bad] = 0
        depth_msg = image_codec.encode(mm, "16UC1")
    stamp = _next_stamp()
    depth_msg.header.stamp = stamp
    _inject(probe, image_codec.encode(probe.frame.rgb, "rgb8", Header(stamp=stamp)), depth_msg)
    msg = probe.spin_until(
        lambda: next(
            (m for m in probe.history[topics.DETECTED_OBJECTS] if m.header.stamp == stamp), None
        ),
        15,
        "detections of the injected frame",
    )
    xyz, _ = msg_to_poses(msg)
    assert len(xyz) == 3 and np.isfinite(xyz).all(), xyz
    errors = [min(np.linalg.norm(p[:2] - t[:2]) for p in xyz) for t in probe.truth]
    assert max(errors) < 0.01, f"centre errors {errors} m with 30 % invalid depth"


def test_empty_table_gives_unseen_objects_and_a_status(graph):
    g, probe, logs = graph
    n = len(probe.history.get(topics.PERCEPTION_STATUS, []))
    stamp = _next_stamp()
    _inject(
        probe,
        image_codec.encode(probe.empty.rgb, "rgb8", Header(stamp=stamp)),
        image_codec.encode(probe.empty.depth, "32FC1", Header(stamp=stamp)),
    )
    msg = probe.spin_until(
        lambda: next(
            (m for m in probe.history[topics.DETECTED_OBJECTS] if m.header.stamp == stamp), None
        ),
        15,
        "detections of the empty table",
    )
    xyz, _ = msg_to_poses(msg)  # one slot per known id, NaN = not seen in this frame
    assert len(xyz) == 3 and np.isnan(xyz).all(), xyz
    status = _wait_status(probe, n, "no objects on the table")
    assert status.level == DiagnosticStatus.WARN
    # the tracker's answer to a frame without detections: tests/test_tracker.py (every object
    # unmatched)
    _keeps_serving(g, probe, logs)


def test_every_numeric_parameter_has_a_range_and_out_of_range_sets_are_refused(graph):
    g, probe, logs = graph
    checked = 0
    for node in NODES:
        names = probe.call(
            ListParameters, f"/{node}/list_parameters", ListParameters.Request(), resend_s=5.0
        ).result.names
        descriptors = probe.call(
            DescribeParameters,
            f"/{node}/describe_parameters",
            DescribeParameters.Request(names=names),
            resend_s=5.0,
        ).descriptors
        numeric = [  # rclpy's own QoS overrides (read-only, start-up only) are not ours
            d
            for d in descriptors
            if d.type in (ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_DOUBLE)
            and not d.name.startswith("qos_overrides.")
        ]
        assert numeric, f"{node} has no numeric parameters?"
        missing = [d.name for d in numeric if not (d.integer_range or d.floating_point_range)]
        assert not missing, f"{node}: numeric parameters without a range: {missing}"
        for d in numeric:
            if d.integer_range:
                value = ParameterValue(
                    type=ParameterType.PARAMETER_INTEGER,
                    integer_value=d.integer_range[0].to_value + 1,
                )
            else:
                hi = d.floating_point_range[
                    0
                ].to_value  # rclpy accepts values within 1e-6 relative of a bound
                value = ParameterValue(
                    type=ParameterType.PARAMETER_DOUBLE, double_value=hi + max(1.0, 0.01 * abs(hi))
                )
            result = probe.call(
                SetParameters,
                f"/{node}/set_parameters",
                SetParameters.Request(parameters=[Parameter(name=d.name, value=value)]),
                resend_s=5.0,
            ).results[0]
            assert not result.successful, f"{node}.{d.name} accepted an out-of-range value"
            checked += 1
    # the push envelope is read at start: an in-range runtime change is refused too, not silently
    # ignored
    for node in ("sim_bridge", "planner"):
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.8)
        result = probe.call(
            SetParameters,
            f"/{node}/set_parameters",
            SetParameters.Request(parameters=[Parameter(name="workspace_x_max", value=value)]),
            resend_s=5.0,
        ).results[0]
        assert not result.successful and "read-only" in result.reason, result
    print(
        f"{checked} numeric parameters over {len(NODES)} nodes: all ranged, out-of-range sets "
        "refused"
    )
    _keeps_serving(g, probe, logs)


def test_planner_refuses_a_goal_with_another_object_count(graph, cell):
    """Last in this module: it ends the planner's episode (state failed), which is the point."""
    g, probe, logs = graph
    n = len(probe.history.get(topics.PLANNER_STATUS, []))
    cell.reset(seed=SEED + 5, n_objects=2)
    goal_rgb = cell.goal_image(cell.poses())
    xyz = np.column_stack([cell.poses()[:, :2], np.full(2, 0.035)])
    probe.goal_objects_pub.publish(poses_to_msg(xyz, None, Header(frame_id=topics.BASE_FRAME)))
    # straight to the planner's inputs (segmentation would refuse this goal itself): the goal's
    # view (the fast camera's frames are the view) and its objects
    goal_view = probe.node.create_publisher(Image, topics.GOAL_VIEW_IMAGE, qos.LATCHED_QOS)
    goal_view.publish(image_codec.encode(goal_rgb, "rgb8", Header(frame_id=topics.CAMERA_FRAME)))
    status = _wait_status(probe, n, "not starting", topic=topics.PLANNER_STATUS, timeout_s=30)
    assert (
        status.level == DiagnosticStatus.ERROR
        and "goal has 2 object(s), the scene 3" in status.message
    )
    assert topics.PUSH not in probe.latest  # nothing was sent to the executor
    probe.spin_until(
        lambda: "goal has 2 object(s), the scene 3" in g.log("planner"),
        10,
        "the refusal in the log",
    )

