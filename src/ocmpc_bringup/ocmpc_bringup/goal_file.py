"""A saved goal: the camera frame of the arranged table as a PNG, and beside it a YAML file with
what the camera was when it was taken (no rclpy here).

`goal.png` holds the colour frame exactly as the camera sent it (RGB, saved losslessly);
`goal.yaml` holds its stamp and frame id, the CameraInfo in the layout of ROS camera calibration
files (camera_info_manager / camera_calibration_parsers: image_width, camera_matrix, ...), the
optical frame's pose in `base`, and, when captured from the simulated cell, the objects' true
poses (what `demo --goal-image` measures success against). A PNG without its YAML is a goal too
(a photo from elsewhere): it has no calibration and no ground truth.
"""

from __future__ import annotations

import datetime
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import yaml

from ocmpc_core.camera_model import CameraModel, pose_matrix, quaternion_from_rotation


class GoalFileError(ValueError):
    """A goal file that cannot be read or written; the message names the file."""


@dataclass(frozen=True)
class GoalImage:
    rgb: np.ndarray  # (H, W, 3) uint8, as the camera sent it
    path: Path
    stamp_s: float | None = None  # when the frame was taken (the camera's clock)
    frame_id: str = ""
    camera: CameraModel | None = None  # intrinsics + pose when it was taken; None: unknown
    # (N, 4) x, y, z (m in `base`), yaw (rad): ground truth, only from the simulated cell
    true_poses: np.ndarray | None = field(default=None, repr=False)


def sidecar(png: Path | str) -> Path:
    """The YAML file that goes with a goal PNG: goal.png -> goal.yaml."""
    return Path(png).with_suffix(".yaml")


def _matrix(rows: int, cols: int, values) -> dict:
    return {"rows": rows, "cols": cols, "data": [float(v) for v in np.ravel(values)]}


def save_goal(goal: GoalImage) -> tuple[Path, Path]:
    """Write the PNG and its YAML; returns both paths. Refuses to write a non-PNG name."""
    png = Path(goal.path)
    if png.suffix.lower() != ".png":
        raise GoalFileError(f"{png}: a goal image is saved as PNG (lossless); name it *.png")
    rgb = np.asarray(goal.rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise GoalFileError(f"{png}: expected an (H, W, 3) uint8 RGB frame, got {rgb.shape} "
                            f"{rgb.dtype}")
    png.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(png), np.ascontiguousarray(rgb[:, :, ::-1])):
        raise GoalFileError(f"{png}: could not be written")
    meta: dict = {
        "image": png.name,
        "captured": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "stamp": goal.stamp_s,
        "frame_id": goal.frame_id,
    }
    if goal.camera is not None:
        c = goal.camera
        P = np.zeros((3, 4))
        P[:, :3] = c.K
        meta["camera_info"] = {
            "image_width": c.width,
            "image_height": c.height,
            "camera_matrix": _matrix(3, 3, c.K),
            "distortion_model": "plumb_bob",
            "distortion_coefficients": _matrix(1, 5, np.zeros(5)),
            "rectification_matrix": _matrix(3, 3, np.eye(3)),
            "projection_matrix": _matrix(3, 4, P),
        }
        T = c.T_base_camera
        meta["camera_pose"] = {
            "frame_id": "base",
            "position": [float(v) for v in T[:3, 3]],
            "orientation_xyzw": [float(v) for v in quaternion_from_rotation(T[:3, :3])],
        }
    if goal.true_poses is not None:
        meta["sim_object_poses_xyz_yaw"] = np.asarray(goal.true_poses, float).round(6).tolist()
    side = sidecar(png)
    side.write_text("# ocmpc goal image (ros2 run ocmpc_bringup goal_image capture)\n"
                    + yaml.safe_dump(meta, sort_keys=False))
    return png, side


def load_goal(path: Path | str) -> GoalImage:
    """Read a goal PNG (or any image OpenCV reads) and its YAML if there is one."""
    path = Path(path)
    if not path.is_file():
        raise GoalFileError(f"{path}: no such file")
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise GoalFileError(f"{path}: not an image OpenCV can read")
    rgb = np.ascontiguousarray(bgr[:, :, ::-1])
    side = sidecar(path)
    if not side.is_file():
        return GoalImage(rgb, path)
    try:
        meta = yaml.safe_load(side.read_text()) or {}
        camera = None
        if "camera_info" in meta and "camera_pose" in meta:
            info, pose = meta["camera_info"], meta["camera_pose"]
            T = pose_matrix(pose["position"], pose["orientation_xyzw"])
            K = np.reshape(info["camera_matrix"]["data"], (3, 3))
            camera = CameraModel(K, int(info["image_width"]), int(info["image_height"]), T)
        poses = meta.get("sim_object_poses_xyz_yaw")
        goal = GoalImage(
            rgb, path, None if meta.get("stamp") is None else float(meta["stamp"]),
            str(meta.get("frame_id") or ""), camera,
            None if poses is None else np.asarray(poses, float).reshape(-1, 4),
        )
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise GoalFileError(f"{side}: not a goal description ({type(exc).__name__}: {exc})") \
            from None
    if camera is not None and (camera.width, camera.height) != (rgb.shape[1], rgb.shape[0]):
        raise GoalFileError(f"{path}: the image is {rgb.shape[1]}x{rgb.shape[0]} but {side.name} "
                            f"describes a {camera.width}x{camera.height} camera")
    return goal
