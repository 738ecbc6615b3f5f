"""The planner's outgoing messages built from the core's results: its status and its RViz markers.

Message types only (diagnostic_msgs, visualization_msgs); no rclpy, so they are unit-testable.
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseArray
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.pose_messages import poses_to_msg
from ocmpc_core.push_answer import PushAnswer

from .episode import ERROR, FAILED, OK, WARN, PlannedPush, PushEpisode, Report
from .mpc import MPCConfig

LEVELS = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN, ERROR: DiagnosticStatus.ERROR}


def status_message(report: Report, last_push: dict[str, float] | None = None) -> DiagnosticStatus:
    """/ocmpc/planner/status: state, step, distances (if known), the last push's timings
    (image_to_push_ms: camera frame -> push sent; plan_ms: of that, planning; frames_behind;
    rollout; samples: the CEM's)."""
    values = [
        KeyValue(key="state", value=report.state),
        KeyValue(key="step", value=str(report.step)),
    ]
    for key, value in (last_push or {}).items():
        text = f"{value:.1f}" if key.endswith("_ms") else str(value)
        values.append(KeyValue(key=key, value=text))
    if report.disagreement_m is not None and np.isfinite(report.disagreement_m).any():
        worst = float(np.nanmax(report.disagreement_m))
        values.append(KeyValue(key="max_detection_disagreement_m", value=f"{worst:.4f}"))
    if report.distances_m is not None:
        values += [
            KeyValue(key="mean_distance_m", value=f"{float(np.mean(report.distances_m)):.4f}"),
            KeyValue(key="max_distance_m", value=f"{float(np.max(report.distances_m)):.4f}"),
        ]
    return DiagnosticStatus(
        level=LEVELS[report.level], name="planner", message=report.message, values=values
    )


def prediction_message(planned: PlannedPush, camera: CameraModel, config: MPCConfig,
                       header: Header) -> PoseArray:
    """/ocmpc/objects/predicted: the model's centres after the push, lifted to the centre plane."""
    plane_z = config.table_z + config.centre_height_m
    return poses_to_msg(camera.pixel_to_plane(planned.predicted_px, plane_z), None, header)


def keep_out_message(controller, header: Header) -> PoseArray:
    """/ocmpc/keep_out: the keep-out objects' centres where the controller estimates them now
    (on the table plane)."""
    zones = controller.keep_out().centres_m
    z = controller.config.table_z
    return poses_to_msg(np.column_stack([zones, np.full(len(zones), z)]), None, header)


def first_push_line(inputs_since_s: float, started_s: float, rollout: str) -> str:
    """The log line of an episode's first push: how long after the planner had everything it
    needs (perf_counter seconds) and after the node started, and which rollout planned it."""
    now = time.perf_counter()
    return (f"first push planned {now - inputs_since_s:.2f} s after the planner had a frame, "
            f"the tracked objects and the goal ({now - started_s:.1f} s after the node "
            f"started), {rollout} rollout")


def searched_samples(controller) -> int | None:
    """The CEM samples per iteration of the controller's last plan (the wider search's after a
    stall; None: a controller without a CEM)."""
    cem = getattr(controller, "active_cem", None)
    return None if cem is None else cem.config.samples


def health(episode: PushEpisode | None, last_push: dict, inputs: dict[str, bool]):
    """The planner's entry on /diagnostics: its episode's phase and push count, the last push's
    timings, or what it still waits for (`inputs`: name -> arrived)."""
    values = dict(last_push)
    if episode is None:
        missing = [name for name, arrived in inputs.items() if not arrived]
        return (DiagnosticStatus.OK, "waiting for " + ", ".join(missing) if missing else
                "starting an episode", values)
    values.update(state=episode.phase, pushes=episode.step)
    level = DiagnosticStatus.ERROR if episode.phase == FAILED else DiagnosticStatus.OK
    return level, f"episode {episode.phase} after {episode.step} push(es)", values


def foreign_answer(answer: PushAnswer) -> str:
    """A push status that names another push than the one in flight."""
    return (f"ignored a push status for another push (push_stamp {answer.push_s:.6f}: "
            f"'{answer.message}'): a late answer or another executor's; still waiting for this "
            "push's")


def log_line(report: Report) -> str:
    """The planner's log line for a report (graph tests and users grep these)."""
    d = report.distances_m
    distance = f"; mean distance {np.mean(d):.3f} m" if d is not None else ""
    return f"[{report.state}] {report.message}{distance}"


def _arrow(header: Header, i: int, ns: str, start, end, rgba, width: float) -> Marker:
    m = Marker(header=header, ns=ns, id=i, type=Marker.ARROW, action=Marker.ADD)
    m.points = [
        Point(x=float(start[0]), y=float(start[1]), z=0.01),
        Point(x=float(end[0]), y=float(end[1]), z=0.01),
    ]
    m.scale.x, m.scale.y, m.scale.z = width, 2 * width, 2 * width
    m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    return m


def plan_markers(
    push: np.ndarray, record, goal_xy: np.ndarray, header: Header, max_samples: int = 50
) -> MarkerArray:
    """DELETEALL, then the last CEM iteration's sampled first pushes (blue), its elites (green),
    the chosen push (red) and the goals (yellow spheres).
    """
    markers = [Marker(header=header, action=Marker.DELETEALL)]
    if record is not None:
        last = record.history[-1]
        for i, k in enumerate(last["elites"]):
            markers.append(
                _arrow(header, i, "elites", *last["samples"][k][0], (0.1, 0.8, 0.1, 0.6), 0.002)
            )
        for i, seq in enumerate(last["samples"][:max_samples]):
            markers.append(_arrow(header, i, "samples", *seq[0], (0.2, 0.3, 0.9, 0.25), 0.001))
    markers.append(_arrow(header, 0, "chosen_push", push[0], push[1], (0.9, 0.1, 0.1, 1.0), 0.005))
    for i, g in enumerate(goal_xy):
        m = Marker(header=header, ns="goal", id=i, type=Marker.SPHERE, action=Marker.ADD)
        m.pose.position = Point(x=float(g[0]), y=float(g[1]), z=0.02)
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = 0.02
        m.color = ColorRGBA(r=1.0, g=0.8, b=0.0, a=0.8)
        markers.append(m)
    return MarkerArray(markers=markers)
