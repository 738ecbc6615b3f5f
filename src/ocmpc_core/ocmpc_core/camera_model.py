"""The one pinhole camera model of the project: pixels <-> rays <-> points in the robot `base`
frame.

Conventions (those of sensor_msgs/CameraInfo and OpenCV): pixel (u, v) has u to the right and
v down, integer coordinates at pixel centres; the optical frame has z forward, x right, y down.
`T_base_camera` is the pose of the optical frame in `base` (a 4x4 homogeneous matrix), i.e. it maps
optical-frame points to base-frame points. Depth follows REP 118: distance along the optical axis.
No rclpy here; `from_camera_info` only reads attributes, so any CameraInfo-shaped object works.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _as_points(values: np.ndarray | list, width: int, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(
            f"{name} must have shape (N, {width}) or ({width},), got {np.shape(values)}"
        )
    return arr


def rotation_from_quaternion(xyzw: np.ndarray | list) -> np.ndarray:
    """3x3 rotation matrix of a unit quaternion given as (x, y, z, w), the ROS order."""
    x, y, z, w = np.asarray(xyzw, dtype=np.float64) / np.linalg.norm(xyzw)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_from_rotation(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a 3x3 rotation matrix (Shepperd's method)."""
    m = np.asarray(rot, dtype=np.float64)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def pose_matrix(translation: np.ndarray | list, quaternion_xyzw: np.ndarray | list) -> np.ndarray:
    """4x4 homogeneous transform from a translation and an (x, y, z, w) quaternion."""
    T = np.eye(4)
    T[:3, :3] = rotation_from_quaternion(quaternion_xyzw)
    T[:3, 3] = np.asarray(translation, dtype=np.float64)
    return T


# REP 103: an optical frame (x right, y down, z forward) in its camera's body frame (x forward,
# y left, z up), as camera drivers publish camera_link -> *_optical_frame
T_LINK_OPTICAL = np.array([[0.0, 0.0, 1.0, 0.0],
                           [-1.0, 0.0, 0.0, 0.0],
                           [0.0, -1.0, 0.0, 0.0],
                           [0.0, 0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class CameraModel:
    """Pinhole intrinsics K (3x3, no distortion), image size, and the optical frame's pose in
    `base`.
    """

    K: np.ndarray
    width: int
    height: int
    T_base_camera: np.ndarray

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64).reshape(3, 3)
        T = np.asarray(self.T_base_camera, dtype=np.float64).reshape(4, 4)
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"camera image size must be positive, got {self.width}x{self.height}")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError(
                f"camera focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}"
            )
        if not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6):
            raise ValueError("T_base_camera's rotation part is not orthonormal")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "T_base_camera", T)

    # ---- construction -------------------------------------------------------------------------
    @classmethod
    def from_vertical_fov(
        cls, width: int, height: int, fovy_deg: float, T_base_camera: np.ndarray
    ) -> "CameraModel":
        """Square pixels, centred principal point, vertical field of view `fovy_deg` (as
        MuJoCo's).
        """
        f = 0.5 * height / np.tan(np.radians(fovy_deg) / 2.0)
        K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
        return cls(K, int(width), int(height), T_base_camera)

    @classmethod
    def from_camera_info(cls, info, T_base_camera: np.ndarray) -> "CameraModel":
        """From a sensor_msgs/CameraInfo (or anything with `k`, `width`, `height`) and the
        extrinsics.
        """
        K = np.asarray(info.k, dtype=np.float64).reshape(3, 3)
        if not np.any(K):
            raise ValueError("CameraInfo.k is all zeros: the camera is not calibrated")
        return cls(K, int(info.width), int(info.height), T_base_camera)

    def camera_info_fields(self) -> dict:
        """The CameraInfo fields this model defines (k, p, d, r, distortion model, size)."""
        P = np.zeros((3, 4))
        P[:, :3] = self.K
        return {
            "width": self.width,
            "height": self.height,
            "distortion_model": "plumb_bob",
            "d": [0.0] * 5,
            "k": self.K.ravel().tolist(),
            "r": np.eye(3).ravel().tolist(),
            "p": P.ravel().tolist(),
        }

    def resized(self, width: int, height: int) -> "CameraModel":
        """The same camera seen at another resolution (pixel-centre convention kept exact)."""
        sx, sy = width / self.width, height / self.height
        K = self.K.copy()
        K[0, 0] *= sx
        K[1, 1] *= sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        return CameraModel(K, int(width), int(height), self.T_base_camera)

    # ---- geometry -----------------------------------------------------------------------------
    @property
    def T_camera_base(self) -> np.ndarray:
        return np.linalg.inv(self.T_base_camera)

    @property
    def position(self) -> np.ndarray:
        """Optical centre in `base`."""
        return self.T_base_camera[:3, 3].copy()

    def metres_per_pixel(self, plane_z: float) -> float:
        """Approximate footprint of one pixel on the horizontal plane z = plane_z (for overhead
        views).
        """
        depth = abs(self.position[2] - plane_z)
        return depth / np.sqrt(self.K[0, 0] * self.K[1, 1])

    def project(self, points_base: np.ndarray | list) -> np.ndarray:
        """(N, 3) points in `base` -> (N, 2) pixels. Points behind the camera give NaN."""
        pts = _as_points(points_base, 3, "points_base")
        cam = pts @ self.T_camera_base[:3, :3].T + self.T_camera_base[:3, 3]
        z = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (cam @ self.K.T)[:, :2] / z[:, None]
        uv[z <= 0] = np.nan
        return uv

    def plane_homography(self, plane_z: float) -> np.ndarray:
        """3x3 H with [u, v, 1] ~ H [x, y, 1] for points (x, y, plane_z) in `base`: `project`
        restricted to a horizontal plane, as one matrix (for batched projection in torch)."""
        T = self.T_camera_base
        return self.K @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 2] * plane_z + T[:3, 3]])

    def pixel_to_ray(self, pixels: np.ndarray | list) -> np.ndarray:
        """(N, 2) pixels -> (N, 3) unit ray directions in `base` (origin: `position`)."""
        px = _as_points(pixels, 2, "pixels")
        homog = np.column_stack([px, np.ones(len(px))])
        rays_cam = homog @ np.linalg.inv(self.K).T
        rays = rays_cam @ self.T_base_camera[:3, :3].T
        return rays / np.linalg.norm(rays, axis=1, keepdims=True)

    def pixel_to_plane(self, pixels: np.ndarray | list, plane_z: float) -> np.ndarray:
        """(N, 2) pixels -> (N, 3) points where their rays meet the horizontal plane z = plane_z.

        Rays parallel to or pointing away from the plane give NaN rows.
        """
        rays = self.pixel_to_ray(pixels)
        origin = self.position
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (plane_z - origin[2]) / rays[:, 2]
        t[~np.isfinite(t) | (t <= 0)] = np.nan
        return origin + rays * t[:, None]

    def pixel_depth_to_base(
        self, pixels: np.ndarray | list, depth: np.ndarray | list
    ) -> np.ndarray:
        """(N, 2) pixels with (N,) REP 118 depths (metres along the optical axis) -> (N, 3) in
        `base`.

        Invalid depths (NaN, inf, <= 0) give NaN rows instead of bogus points.
        """
        px = _as_points(pixels, 2, "pixels")
        d = np.asarray(depth, dtype=np.float64).reshape(-1)
        if len(d) != len(px):
            raise ValueError(f"got {len(px)} pixels but {len(d)} depths")
        d = np.where(np.isfinite(d) & (d > 0), d, np.nan)
        homog = np.column_stack([px, np.ones(len(px))])
        cam = (homog @ np.linalg.inv(self.K).T) * d[:, None]
        return cam @ self.T_base_camera[:3, :3].T + self.T_base_camera[:3, 3]

    def sample_depth(self, depth_image: np.ndarray, pixels: np.ndarray | list) -> np.ndarray:
        """Depth at the nearest pixel of each (u, v); NaN outside the image."""
        px = np.rint(_as_points(pixels, 2, "pixels"))
        out = np.full(len(px), np.nan)
        ok = np.isfinite(px).all(axis=1)
        ok &= (px[:, 0] >= 0) & (px[:, 0] < depth_image.shape[1])
        ok &= (px[:, 1] >= 0) & (px[:, 1] < depth_image.shape[0])
        idx = px[ok].astype(int)
        out[ok] = depth_image[idx[:, 1], idx[:, 0]]
        return out
