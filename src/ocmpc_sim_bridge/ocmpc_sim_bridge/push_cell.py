"""The simulated Sawyer + Kinect pushing cell: a pure core (no rclpy) over MuJoCo.

`PushCell` stands in for the real cell: `reset` lays out randomly composed objects, `push` runs
one straight stroke of the finger exactly as the real robot does (appendix A of the paper: go
above the start, lower to table height, push in a line to the end, lift and retract out of
view), `render` gives what the overhead RGB-D camera sees, `object_states` the ground truth for
training/evaluation. Frames: metres in the robot `base` frame (x forward, y left, z up); the
table top is z = table_z.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.push_envelope import PushEnvelope, PushRejected
from ocmpc_sawyer.finger_ik import FingerIK
from ocmpc_sawyer.push_path import PushPathConfig, Unreachable
from ocmpc_sawyer.sawyer_kinematics import arm_mjcf

from .cell_scene import ObjectRanges, ObjectSpec, build_mjcf, sample_objects
from .offscreen_renderer import OffscreenRenderer
from .sim_arm import Execution, SimArm

# Optical frame of an overhead camera looking straight down with image-up = +x (away from the
# robot):
# optical x = -y_base, optical y = -x_base, optical z = -z_base.
_R_BASE_OPTICAL_DOWN = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


# bounding circles of different objects stay this far apart in generated layouts
LAYOUT_CLEARANCE_M = 0.01


def circles_apart(
    xy: np.ndarray, radii: np.ndarray, clearance: float = LAYOUT_CLEARANCE_M
) -> bool:
    """Whether objects at `xy` (N, 2) with bounding `radii` are pairwise `clearance` apart."""
    return all(
        np.linalg.norm(xy[i] - xy[j]) > radii[i] + radii[j] + clearance
        for i in range(len(xy))
        for j in range(i)
    )


def on_footprint(objects: list[ObjectSpec], poses: np.ndarray, xy, clearance: float) -> bool:
    """Whether the point `xy` lies on an object's footprint grown by `clearance`, the objects at
    `poses` (N, 3) of (x, y, yaw)."""
    for spec, (x, y, yaw) in zip(objects, poses):
        c, s = np.cos(yaw), np.sin(yaw)
        dx, dy = np.asarray(xy, dtype=np.float64) - (x, y)
        if spec.contains(np.array([c * dx + s * dy, -s * dx + c * dy]), margin=-clearance):
            return True
    return False


def _mujoco_xyaxes(camera: CameraModel) -> tuple[float, ...]:
    """MuJoCo cameras look along -z with image-up = +y: flip the optical frame's y and z."""
    R = camera.T_base_camera[:3, :3]
    return tuple(float(v) for v in (*R[:, 0], *(-R[:, 1])))


ROBOTS = ("finger", "sawyer")


@dataclass
class CellConfig:
    """Geometry of the cell. Defaults: a 0.44 m square workspace seen from 0.6 m above by a camera
    with the Kinect V2 colour camera's 53.8 deg vertical field of view.
    """

    image_width: int = 128
    image_height: int = 128
    fovy_deg: float = 53.8
    camera_height_m: float = 0.6
    table_z: float = 0.0
    envelope: PushEnvelope = field(default_factory=PushEnvelope)
    object_margin_m: float = 0.03  # objects are laid out this far inside the workspace
    finger_radius_m: float = 0.01
    finger_clearance_m: float = 0.005  # finger tip height above the table while pushing
    push_speed_mps: float = 0.2  # bounded end-effector speed along the stroke
    settle_time_s: float = 0.3  # longest wait for objects to come to rest after a push
    timestep_s: float = 0.002
    park_xyz: tuple[float, float, float] = (0.15, 0.0, 0.5)  # retracted, out of the camera's view
    ranges: ObjectRanges = field(default_factory=ObjectRanges)
    # "finger": a floating finger that strokes at push_speed_mps (fast; data collection, the
    # in-process benchmark); "sawyer": the arm, each push through IK and its joint servos
    robot: str = "finger"
    speed_ratio: float = 0.3  # sawyer: share of each joint's velocity limit (Intera's default)

    def __post_init__(self) -> None:
        if self.robot not in ROBOTS:
            raise ValueError(f"robot must be one of {', '.join(ROBOTS)}, got {self.robot!r}")

    @property
    def table_centre(self) -> tuple[float, float]:
        c = self.envelope.centre
        return float(c[0]), float(c[1])

    def camera_model(self) -> CameraModel:
        T = np.eye(4)
        T[:3, :3] = _R_BASE_OPTICAL_DOWN
        T[:3, 3] = [*self.table_centre, self.table_z + self.camera_height_m]
        return CameraModel.from_vertical_fov(self.image_width, self.image_height, self.fovy_deg, T)


@dataclass(frozen=True)
class ObjectState:
    """Ground truth of one object: centre (metres, `base`), yaw, and the centre's pixel."""

    xy: np.ndarray
    z: float
    yaw: float
    pixel: np.ndarray  # (u, v) projection of the top face's centre


@dataclass(frozen=True)
class PushOutcome:
    executed: bool
    reason: str = ""
    sim_time_s: float = 0.0


@dataclass(frozen=True)
class Frame:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray | None  # (H, W) float32 metres along the optical axis
    segmentation: np.ndarray | None  # (H, W) int16: 0 table, k+1 object k, -1 finger


class PushCell:
    """One simulated cell. Not thread-safe; one per process (each owns a GL context)."""

    def __init__(self, config: CellConfig | None = None) -> None:
        self.config = config or CellConfig()
        self.camera = self.config.camera_model()
        self._renderer = OffscreenRenderer(self.config.image_width, self.config.image_height)
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self.objects: list[ObjectSpec] = []
        self.seed: int | None = None
        self.arm: SimArm | None = None  # robot "sawyer": the arm in the current model
        self._ik = FingerIK() if self.config.robot == "sawyer" else None
        self.last_execution: Execution | None = None  # robot "sawyer": the last push's motion

    # ---- episode ------------------------------------------------------------------------------
    def reset(
        self,
        seed: int,
        n_objects: int = 2,
        shapes: tuple[str, ...] = ("l",),
        poses: np.ndarray | None = None,
    ) -> list[ObjectState]:
        """New random objects (composition and layout drawn from `seed`), at rest on the table.

        `poses` (N, 3) of (x, y, yaw) places them instead of the random layout.
        """
        rng = np.random.default_rng(seed)
        objects = sample_objects(rng, n_objects, tuple(shapes), self.config.ranges)
        cfg = self.config
        cam = self.camera.position
        xml = build_mjcf(
            objects,
            table_z=cfg.table_z,
            table_centre=cfg.table_centre,
            camera_pos=tuple(cam),
            camera_xyaxes=_mujoco_xyaxes(self.camera),
            fovy_deg=cfg.fovy_deg,
            image_size=(cfg.image_width, cfg.image_height),
            finger_radius=cfg.finger_radius_m,
            park_pos=cfg.park_xyz,
            timestep=cfg.timestep_s,
            arm=arm_mjcf(finger_radius_m=cfg.finger_radius_m) if self._ik else None,
        )
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.arm = SimArm(self.model, self.data, self._ik) if self._ik else None
        self.objects, self.seed = objects, seed
        self._renderer.set_model(self.model, "overhead")
        m = self.model
        self._finger_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "finger")
        self._object_of_geom = np.full(m.ngeom, -1, np.int32)
        self._qadr = []
        for k in range(len(objects)):
            body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"obj{k}")
            self._object_of_geom[m.geom_bodyid == body] = k
            self._qadr.append(int(m.jnt_qposadr[m.body_jntadr[body]]))
        self._label_of_geom = np.zeros(m.ngeom + 1, np.int16)  # index g+1; -1 (no geom) -> 0
        self._label_of_geom[1:] = np.where(self._object_of_geom >= 0, self._object_of_geom + 1, 0)
        self._label_of_geom[self._finger_geom + 1] = -1
        layout = self._random_layout(rng) if poses is None else np.asarray(poses, dtype=np.float64)
        self.set_poses(layout)
        self.settle()
        return self.object_states()

    def _random_layout(self, rng: np.random.Generator) -> np.ndarray:
        """Non-overlapping (x, y, yaw) inside the workspace (bounding circles 1 cm apart)."""
        env, margin = self.config.envelope, self.config.object_margin_m
        radii = [o.bounding_radius for o in self.objects]
        for _ in range(2000):
            placed: list[np.ndarray] = []
            for r in radii:
                lo = np.array([env.x_min, env.y_min]) + margin + r
                hi = np.array([env.x_max, env.y_max]) - margin - r
                xy = rng.uniform(lo, hi)
                if all(
                    np.linalg.norm(xy - p[:2]) > r + rq + LAYOUT_CLEARANCE_M
                    for p, rq in zip(placed, radii)
                ):
                    placed.append(np.array([*xy, rng.uniform(-np.pi, np.pi)]))
                else:
                    break
            if len(placed) == len(radii):
                return np.array(placed)
        raise RuntimeError(
            f"could not lay out {len(radii)} objects without overlap in the workspace"
        )

    def goal_poses(self, rng: np.random.Generator, distance_m: float) -> np.ndarray:
        """A goal configuration: each object moved `distance_m` in a random direction (and turned),
        inside the workspace and clear of the others (bounding circles 1 cm apart).
        """
        env, margin = self.config.envelope, self.config.object_margin_m
        radii = [o.bounding_radius for o in self.objects]
        current = self.poses()
        for _ in range(2000):
            angles = rng.uniform(-np.pi, np.pi, len(radii))
            goal = current.copy()
            goal[:, :2] += distance_m * np.column_stack([np.cos(angles), np.sin(angles)])
            goal[:, 2] = rng.uniform(-np.pi, np.pi, len(radii))
            inside = all(
                env.x_min + margin + r <= x <= env.x_max - margin - r
                and env.y_min + margin + r <= y <= env.y_max - margin - r
                for (x, y, _), r in zip(goal, radii)
            )
            apart = circles_apart(goal[:, :2], radii)
            if inside and apart:
                return goal
        raise RuntimeError(f"no goal {distance_m} m away fits in the workspace for this layout")

    def set_poses(self, poses: np.ndarray) -> None:
        """Teleport each object to (x, y, yaw), resting on the table, at rest; finger parked."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        if len(poses) != len(self.objects):
            raise ValueError(f"got {len(poses)} poses for {len(self.objects)} objects")
        d = self.data
        for k, (x, y, yaw) in enumerate(poses):
            a = self._qadr[k]
            d.qpos[a : a + 3] = [x, y, self.config.table_z + self.objects[k].height / 2 + 1e-4]
            d.qpos[a + 3 : a + 7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        d.qvel[:] = 0.0
        if self.arm is not None:
            self.arm.place(self.arm.park_q)
        else:
            d.mocap_pos[0] = self.config.park_xyz
        mujoco.mj_forward(self.model, d)

    # ---- acting -------------------------------------------------------------------------------
    def push(self, start_xy: np.ndarray | list, end_xy: np.ndarray | list) -> PushOutcome:
        """One push. Raises PushRejected (nothing moves) when it breaks the envelope.

        If the finger would land on an object at the start it is not lowered (as a real arm's
        contact check would stop it): the outcome says so and nothing moves.
        """
        self._require_reset()
        start, end = self.config.envelope.check(start_xy, end_xy)
        if self.arm is not None:
            return self._arm_push(start, end)
        m, d, cfg = self.model, self.data, self.config
        z_push = cfg.table_z + cfg.finger_clearance_m
        t0 = d.time
        d.mocap_pos[0] = [start[0], start[1], z_push]
        mujoco.mj_forward(m, d)
        blocked = self._finger_contacts()
        if blocked:
            self._park()
            return PushOutcome(
                False,
                f"push start ({start[0]:.3f}, {start[1]:.3f}) lies on object "
                f"{blocked[0]}; finger not lowered",
            )
        length = float(np.linalg.norm(end - start))
        n_steps = max(1, int(np.ceil(length / (cfg.push_speed_mps * m.opt.timestep))))
        for i in range(1, n_steps + 1):
            xy = start + (end - start) * (i / n_steps)
            d.mocap_pos[0, :2] = xy
            mujoco.mj_step(m, d)
        self._park()
        self.settle()
        return PushOutcome(True, "", float(d.time - t0))

    def _arm_push(self, start: np.ndarray, end: np.ndarray) -> PushOutcome:
        cfg, t0 = self.config, self.data.time
        if self.occupied(start):
            return PushOutcome(False, f"push start ({start[0]:.3f}, {start[1]:.3f}) lies on an "
                                      "object; finger not lowered")
        path = PushPathConfig(contact_height_m=cfg.finger_clearance_m)
        try:
            self.last_execution, _ = self.arm.push(start, end, cfg.table_z, path, cfg.speed_ratio)
        except Unreachable as exc:
            return PushOutcome(False, f"push not reachable: {exc}")
        self.settle()
        return PushOutcome(True, "", float(self.data.time - t0))

    def _finger_contacts(self) -> list[int]:
        d = self.data
        hits = []
        for c in d.contact[: d.ncon]:
            if c.dist < 0 and self._finger_geom in (c.geom1, c.geom2):
                other = c.geom2 if c.geom1 == self._finger_geom else c.geom1
                if self._object_of_geom[other] >= 0:
                    hits.append(int(self._object_of_geom[other]))
        return sorted(set(hits))

    def _park(self) -> None:
        if self.arm is not None:
            return  # the arm's trajectories end at its park pose
        self.data.mocap_pos[0] = self.config.park_xyz
        mujoco.mj_forward(self.model, self.data)

    def settle(self) -> None:
        """Step until every object is (nearly) at rest, at most `settle_time_s`."""
        m, d = self.model, self.data
        for _ in range(int(self.config.settle_time_s / m.opt.timestep)):
            mujoco.mj_step(m, d)
            if np.abs(d.qvel).max(initial=0.0) < 2e-3:
                break

    # ---- sensing ------------------------------------------------------------------------------
    def snapshot(self) -> mujoco.MjData:
        """A copy of the world now: `render(of=...)` draws it while the physics goes on (the
        bridge's arm keeps real time on another thread while a Kinect-size frame renders)."""
        self._require_reset()
        return copy.copy(self.data)

    def render(self, depth: bool = True, segmentation: bool = True,
               of: mujoco.MjData | None = None) -> Frame:
        """The camera's frame of the world now, or of a `snapshot` of this scene."""
        self._require_reset()
        rgb, depth_m, geom_ids = self._renderer.render(
            self.data if of is None else of, depth=depth, segmentation=segmentation
        )
        seg = self._label_of_geom[geom_ids + 1] if segmentation else None
        return Frame(rgb, depth_m, seg)

    def object_states(self) -> list[ObjectState]:
        self._require_reset()
        states = []
        for k, spec in enumerate(self.objects):
            a = self._qadr[k]
            x, y, z = self.data.qpos[a : a + 3]
            w, qx, qy, qz = self.data.qpos[a + 3 : a + 7]
            yaw = float(np.arctan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz)))
            top = [x, y, self.config.table_z + spec.height]
            states.append(
                ObjectState(np.array([x, y]), float(z), yaw, self.camera.project(top)[0])
            )
        return states

    def occupied(self, xy: np.ndarray | list, clearance: float | None = None) -> bool:
        """Whether the finger placed at `xy` would touch an object (footprints grown by
        `clearance`, default the finger radius): what data collection avoids when choosing push
        starts.
        """
        r = self.config.finger_radius_m if clearance is None else clearance
        return on_footprint(self.objects, self.poses(), xy, r)

    @property
    def object_qpos_addresses(self) -> list[int]:
        """Where each object's free joint (x, y, z, quaternion) starts in `qpos`."""
        self._require_reset()
        return list(self._qadr)

    def poses(self) -> np.ndarray:
        """(N, 3) of (x, y, yaw): what `set_poses` and `render_configuration` take."""
        return np.array([[*s.xy, s.yaw] for s in self.object_states()])

    def render_configuration(self, poses: np.ndarray) -> Frame:
        """What the camera would see with the objects at `poses`; the scene is left as it was."""
        self._require_reset()
        saved = (self.data.qpos.copy(), self.data.qvel.copy(), self.data.time)
        try:
            self.set_poses(poses)
            return self.render()
        finally:
            self.data.qpos[:], self.data.qvel[:], self.data.time = saved
            mujoco.mj_forward(self.model, self.data)

    def background_image(self) -> np.ndarray:
        """The empty table as the camera sees it (the reference for background subtraction)."""
        away = np.array([[-10.0 - 2 * k, 0.0, 0.0] for k in range(len(self.objects))])
        return self.render_configuration(away).rgb

    def goal_image(self, poses: np.ndarray) -> np.ndarray:
        """The RGB goal image a user would publish for a goal configuration (x, y, yaw) per
        object.
        """
        return self.render_configuration(poses).rgb

    def _require_reset(self) -> None:
        if self.data is None:
            raise RuntimeError("PushCell: call reset() before using the cell")

    def close(self) -> None:
        self._renderer.close()


__all__ = ["CellConfig", "Frame", "ObjectState", "PushCell", "PushOutcome", "PushRejected"]
