"""Pushes seen on the graph, assembled into videos of the dataset schema (`push_dataset`), and the
folder they go to.

A video is T pushes and the T+1 frames around them: frame 0 is the newest frame before the first
push; frame t+1 is the first frame from the push status' `frame_stamp` on (the arm has parked), or,
for an answer without one (not executed, rejected), the first frame after the answer. A push nobody
answers within `timeout_s`, or a new push sent while one is unanswered, discards the video in
progress: what happened to the scene is unknown. Object ids are kept by continuity within a video:
each frame's centres are put in the order that moves them least from the frame before
(segmentation's ids come from appearance and swapped between two similar objects in 2 of the first
40 recorded videos; a push moves an object 5 cm at most). A push sent after the last one was
answered waits for that one's after-frame, which must be stamped before it (later frames may show
the arm on its way); if none comes, the video is discarded. Each finished video is one shard,
written atomically; a restarted recorder resumes after the last complete shard, so a kill loses at
most the video in progress. No rclpy here; times are seconds.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from itertools import permutations
from pathlib import Path

import numpy as np

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.push_answer import PUSH_TIMEOUT_S, PushAnswer, at_or_after
from ocmpc_core.push_dataset import complete_shards, shard_path, write_meta, write_shard

PROTOCOL = "graph_recording"
UNSEEN_COST_PX = 20.0  # matching an unseen object to a seen one costs as much as this much motion


def continuity_order(previous_px: np.ndarray, current_px: np.ndarray) -> np.ndarray:
    """The order of `current_px`'s rows (N, 2; NaN: unseen) that moves the objects least from
    `previous_px` (same N): a permutation. Exhaustive over permutations, so for N <= 6."""
    n = len(current_px)
    if n != len(previous_px) or n < 2 or n > 6:
        return np.arange(n)
    d = np.linalg.norm(previous_px[:, None] - current_px[None], axis=-1)  # (prev, cur)
    seen_p, seen_c = np.isfinite(previous_px).all(1), np.isfinite(current_px).all(1)
    d = np.where(seen_p[:, None] & seen_c[None], d,
                 np.where(seen_p[:, None] == seen_c[None], 0.0, UNSEEN_COST_PX))
    best = min(permutations(range(n)), key=lambda p: (d[np.arange(n), list(p)].sum(), p))
    return np.array(best)


@dataclass(frozen=True)
class RecordedFrame:
    stamp_s: float
    rgb: np.ndarray  # (H, W, 3) uint8, the model view
    depth: np.ndarray | None  # (H, W) metres in the view, or None
    centres_m: np.ndarray  # (N, 2) base xy by object id, NaN: not seen
    centres_px: np.ndarray  # (N, 2) view pixels


@dataclass
class _Push:
    stamp_s: float
    start: np.ndarray
    end: np.ndarray
    sent_s: float  # clock time the push was seen
    resume_s: float | None = None  # the after-frame is the first from here on
    executed: bool = False


@dataclass
class VideoRecorder:
    pushes_per_video: int
    camera: CameraModel  # the view's camera: pushes are projected into its pixels
    table_z: float = 0.0
    timeout_s: float = PUSH_TIMEOUT_S
    frames: list[RecordedFrame] = field(default_factory=list)
    pushes: list[_Push] = field(default_factory=list)
    last: RecordedFrame | None = None
    pending: _Push | None = None
    # sent while `pending` waits for its answer or after-frame: topics are not ordered with one
    # another, so a busy recorder may take the next push before the last one's answer
    queued: _Push | None = None

    def __post_init__(self) -> None:
        if self.pushes_per_video < 1:
            raise ValueError(f"pushes_per_video must be >= 1, got {self.pushes_per_video}")

    def discard(self) -> int:
        """Forget the video in progress; how many pushes it had."""
        n = len(self.pushes)
        self.frames, self.pushes, self.pending, self.queued = [], [], None, None
        return n

    def push(self, stamp_s: float, start, end, now_s: float) -> str | None:
        """A push was sent; returns why the video in progress was discarded, if it was."""
        reason = None
        new = _Push(stamp_s, np.asarray(start, float), np.asarray(end, float), now_s)
        if self.pending is not None and self.queued is None:
            self.queued = new  # whether it overlapped the last one, that one's frame tells
            return None
        if self.pending is not None:
            reason = f"a new push came before the answer to the last; {self.discard()} pushes lost"
        if not self.frames:
            if self.last is None or not at_or_after(stamp_s, self.last.stamp_s):
                return reason or "push ignored: no frame before it yet"
            self.frames = [self.last]
        self.pending = new
        return reason

    def answered(self, answer: PushAnswer) -> None:
        """An executor's status: used if it answers a push held (pending or queued)."""
        held = [p for p in (self.pending, self.queued) if p is not None and p.resume_s is None
                and answer.push_s is not None and answer.answers(p.stamp_s)]
        if not held:
            return  # not a push we hold
        newest = self.last.stamp_s if self.last is not None else -np.inf
        held[0].resume_s = answer.frame_s if answer.frame_s is not None \
            else np.nextafter(newest, np.inf)
        held[0].executed = answer.executed

    def tick(self, now_s: float) -> str | None:
        """Why the video was discarded, if its push went unanswered for `timeout_s`."""
        p = self.pending
        if p is not None and p.resume_s is None and now_s - p.sent_s > self.timeout_s:
            return f"no status for a push within {self.timeout_s:.0f} s; {self.discard()} " \
                "pushes lost"
        return None

    def frame(self, frame: RecordedFrame) -> tuple[dict | None, str | None]:
        """A complete frame (view, detections, depth), in stamp order: (a finished video's
        arrays, why the video in progress was discarded), either None."""
        self.last = frame
        p = self.pending
        if p is None or p.resume_s is None or not at_or_after(frame.stamp_s, p.resume_s):
            return None, None
        q = self.queued
        if q is not None and frame.stamp_s > q.stamp_s:
            lost = self.discard()
            return None, f"no frame between a push's answer and the next push; {lost} pushes lost"
        self.pushes.append(p)
        self.frames.append(self._continued(frame))
        self.pending, self.queued = q, None
        if len(self.pushes) < self.pushes_per_video:
            return None, None
        video = self._arrays()
        self.frames, self.pushes = [], []
        if self.pending is not None:  # the queued push opens the next video from this frame
            self.frames = [frame]
        return video, None

    def _continued(self, frame: RecordedFrame) -> RecordedFrame:
        """`frame` with its objects in the order that continues the video's last frame."""
        prev = self.frames[-1].centres_px
        if len(prev) != len(frame.centres_px):
            return frame
        order = continuity_order(prev, frame.centres_px)
        return replace(frame, centres_m=frame.centres_m[order], centres_px=frame.centres_px[order])

    def _arrays(self) -> dict:
        n = max(len(f.centres_m) for f in self.frames)

        def pad(a: np.ndarray) -> np.ndarray:
            return np.pad(a, [(0, n - len(a)), (0, 0)], constant_values=np.nan)

        actions_m = np.array([[p.start, p.end] for p in self.pushes])
        flat = np.column_stack([actions_m.reshape(-1, 2), np.full(actions_m.size // 2,
                                                                  self.table_z)])
        video = {
            "images": np.stack([f.rgb for f in self.frames]),
            "actions_m": actions_m,
            "actions_px": self.camera.project(flat).reshape(actions_m.shape),
            "executed": np.array([p.executed for p in self.pushes]),
            "centres_m": np.stack([pad(f.centres_m) for f in self.frames]),
            "centres_px": np.stack([pad(f.centres_px) for f in self.frames]),
            "yaw": np.full((len(self.frames), n), np.nan),  # segmentation gives no yaw
            "ids": np.arange(n),
            "n_objects": n,
            "seed": -1,
            "objects_json": json.dumps({"stamps": [f.stamp_s for f in self.frames]}),
        }
        if all(f.depth is not None for f in self.frames):
            video["depth"] = np.stack([f.depth for f in self.frames])
        return video


class RecordingFolder:
    """Where recorded videos go: one shard per video, numbered on from the last complete one."""

    def __init__(self, folder: Path | str, meta: dict) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        write_meta(self.folder, {**meta, "protocol": PROTOCOL})  # DatasetError on other settings
        for partial in self.folder.glob("*.partial"):
            partial.unlink()  # a video that was being written when the recorder was killed
        done = complete_shards(self.folder)
        self.next_index = max(done) + 1 if done else 0

    @property
    def videos(self) -> int:
        return len(complete_shards(self.folder))

    def write(self, video: dict, view: CameraModel, table_z: float, envelope_json: str,
              source: CameraModel | None = None) -> Path:
        attrs = {
            "camera_K": view.K,
            "T_base_camera": view.T_base_camera,
            "image_width": view.width,
            "image_height": view.height,
            "table_z": table_z,
            "envelope": envelope_json,
            "protocol": PROTOCOL,
        }
        if source is not None:
            attrs.update(source_camera_K=source.K, source_width=source.width,
                         source_height=source.height)
        path = shard_path(self.folder, self.next_index)
        write_shard(path, [{**video, "video_index": self.next_index}], attrs,
                    with_depth="depth" in video)
        self.next_index += 1
        return path
