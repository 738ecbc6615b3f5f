"""The static part of a TF tree, as /tf_static carries it: parent -> child transforms and lookups
along the tree.

Why not tf2_ros: it is not on PyPI (an apt install has it), and the graph needs only static frames
(the camera's calibration, a driver's optical frames, fixed robot links), so a walk up a tree of
4x4 matrices is all a lookup takes. No rclpy here; `pose_messages` converts TransformStamped.
"""

from __future__ import annotations

import numpy as np


class TransformLookupError(LookupError):
    """No chain of static transforms joins the two frames; the message names what is known."""


class StaticTransforms:
    """Static transforms by child frame (each frame has one parent, as in tf2; a newer transform
    for a child replaces the older), and `lookup` between any two frames of one tree."""

    def __init__(self) -> None:
        self._parent: dict[str, tuple[str, np.ndarray]] = {}  # child -> (parent, T_parent_child)

    def set(self, parent: str, child: str, T_parent_child: np.ndarray) -> None:
        if not parent or not child:
            raise ValueError(f"a transform needs both frame names, got {parent!r} -> {child!r}")
        if parent == child:
            raise ValueError(f"a transform from '{parent}' to itself")
        T = np.asarray(T_parent_child, dtype=np.float64).reshape(4, 4)
        self._parent[child] = (parent, T.copy())

    def frames(self) -> set[str]:
        return set(self._parent) | {parent for parent, _ in self._parent.values()}

    def _to_root(self, frame: str) -> tuple[str, np.ndarray]:
        """(root frame, T_root_frame)."""
        T = np.eye(4)
        seen = {frame}
        while frame in self._parent:
            parent, T_parent_frame = self._parent[frame]
            T = T_parent_frame @ T
            if parent in seen:
                raise TransformLookupError(f"the static transforms form a loop through '{parent}'")
            seen.add(parent)
            frame = parent
        return frame, T

    def lookup(self, target: str, source: str) -> np.ndarray:
        """T_target_source (4x4): maps a point in `source` coordinates to `target` coordinates,
        i.e. the pose of `source` in `target` (tf2's lookup_transform(target, source))."""
        known = self.frames()
        for frame in (target, source):
            if frame not in known:
                raise TransformLookupError(
                    f"no static transform names frame '{frame}' (known: "
                    f"{', '.join(sorted(known)) or 'none yet'})")
        target_root, T_root_target = self._to_root(target)
        source_root, T_root_source = self._to_root(source)
        if target_root != source_root:
            raise TransformLookupError(
                f"'{target}' and '{source}' are in two unconnected trees (roots "
                f"'{target_root}' and '{source_root}')")
        return np.linalg.inv(T_root_target) @ T_root_source
