"""The Sawyer's arm as a MuJoCo model: the kinematic chain of Rethink Robotics'
`sawyer_description` URDF (Apache-2.0; joint origins, axes, position and velocity limits copied
from `sawyer_base.urdf.xacro`), simple capsule/sphere shapes instead of the meshes, and a finger
tool on the hand's flange.

One model serves two users: the push executor's IK (the real robot's kinematics) and the simulated
cell's arm (the same bodies, position-controlled). Frames: the arm's `base` is the cell's `base`
(REP 103: x ahead, z up); `finger_tip` is the site at the finger's end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ocmpc_core.camera_model import quaternion_from_rotation

JOINT_NAMES = tuple(f"right_j{i}" for i in range(7))


@dataclass(frozen=True)
class SawyerJoint:
    name: str
    xyz: tuple[float, float, float]  # origin in the parent link (m)
    rpy: tuple[float, float, float]  # URDF fixed-axis roll, pitch, yaw (rad)
    lower: float
    upper: float
    velocity: float  # rad/s
    shape: tuple[str, float, float]  # the child link's collision stand-in: (kind, radius, length)


_PI_2 = 1.57079632679
# right_j0 ... right_j6 from sawyer_base.urdf.xacro (the child link's shape: its URDF collision's)
CHAIN = (
    SawyerJoint("right_j0", (0.0, 0.0, 0.08), (0.0, 0.0, 0.0), -3.0503, 3.0503, 1.74,
                ("sphere", 0.07, 0.0)),
    SawyerJoint("right_j1", (0.081, 0.05, 0.237), (-_PI_2, _PI_2, 0.0), -3.8095, 2.2736, 1.328,
                ("sphere", 0.07, 0.0)),
    SawyerJoint("right_j2", (0.0, -0.14, 0.1425), (_PI_2, 0.0, 0.0), -3.0426, 3.0426, 1.957,
                ("capsule", 0.06, 0.26)),
    SawyerJoint("right_j3", (0.0, -0.042, 0.26), (-_PI_2, 0.0, 0.0), -3.0439, 3.0439, 1.957,
                ("sphere", 0.06, 0.0)),
    SawyerJoint("right_j4", (0.0, -0.125, -0.1265), (_PI_2, 0.0, 0.0), -2.9761, 2.9761, 3.485,
                ("capsule", 0.045, 0.26)),
    SawyerJoint("right_j5", (0.0, 0.031, 0.275), (-_PI_2, 0.0, 0.0), -2.9761, 2.9761, 3.485,
                ("sphere", 0.05, 0.0)),
    SawyerJoint("right_j6", (0.0, -0.11, 0.1053), (-_PI_2, -0.17453, 3.1416), -4.7124, 4.7124,
                4.545, ("cylinder", 0.045, 0.05)),
)
HAND_XYZ, HAND_YAW = (0.0, 0.0, 0.0245), _PI_2  # right_l6 -> right_hand (the flange)
VELOCITY_LIMITS = np.array([j.velocity for j in CHAIN])
LOWER = np.array([j.lower for j in CHAIN])
UPPER = np.array([j.upper for j in CHAIN])


def rpy_to_quaternion_wxyz(rpy: tuple[float, float, float]) -> np.ndarray:
    """URDF rpy (R = Rz(yaw) Ry(pitch) Rx(roll)) -> MuJoCo's (w, x, y, z)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    x, y_, z, w = quaternion_from_rotation(rz @ ry @ rx)
    return np.array([w, x, y_, z])


def _geom(shape: tuple[str, float, float], name: str) -> str:
    kind, radius, length = shape
    if kind == "sphere":
        return f'<geom name="{name}" type="sphere" size="{radius}" class="arm"/>'
    # along the link's z, from its origin (the URDF shapes are centred a bit up the link)
    return (f'<geom name="{name}" type="{kind}" size="{radius} {length / 2:.4f}" '
            f'pos="0 0 {length / 2:.4f}" class="arm"/>')


def _f(v) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def arm_mjcf(finger_length_m: float = 0.12, finger_radius_m: float = 0.01,
             base_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0),
             kp: float = 2000.0) -> tuple[str, str, str]:
    """The arm as MJCF fragments: its `<default>` classes, its `<body>` tree (for a worldbody;
    links gravity-compensated, as Sawyer's controller does) and its position actuators."""
    body = [f'<body name="right_arm_base_link" pos="{_f(base_xyz)}">',
            '<geom name="arm_base" type="cylinder" size="0.08 0.12" pos="0 0 0.12" class="arm"/>']
    for j in CHAIN:
        link = j.name.replace("right_j", "right_l")
        quat = _f(rpy_to_quaternion_wxyz(j.rpy))
        body += [f'<body name="{link}" pos="{_f(j.xyz)}" quat="{quat}" gravcomp="1">',
                 f'<joint name="{j.name}" axis="0 0 1" range="{j.lower} {j.upper}" class="arm"/>',
                 _geom(j.shape, f"{link}_shape")]
    body += [f'<body name="right_hand" pos="{_f(HAND_XYZ)}" '
             f'quat="{_f(rpy_to_quaternion_wxyz((0.0, 0.0, HAND_YAW)))}" gravcomp="1">',
             f'<geom name="finger" type="capsule" size="{finger_radius_m} '
             f'{finger_length_m / 2:.4f}" pos="0 0 {finger_length_m / 2:.4f}" class="finger"/>',
             f'<site name="finger_tip" pos="0 0 {finger_length_m + finger_radius_m:.4f}" '
             'size="0.004"/>',
             "</body>"]
    body += ["</body>"] * (len(CHAIN) + 1)
    # collision bits: links (4) touch the table and objects (1) but not each other; the finger (2)
    # touches objects (they carry 1 | 2) but not the table, as the sim cell's floating finger
    defaults = ('<default class="arm"><joint limited="true" damping="5" armature="0.1"/>'
                '<geom rgba="0.5 0.1 0.1 1" contype="4" conaffinity="1"/></default>'
                '<default class="finger"><geom rgba="0.2 0.2 0.22 1" contype="2" conaffinity="0"'
                ' friction="0.3 0.005 0.0001"/></default>')
    actuators = "".join(
        f'<position name="{j.name}_servo" joint="{j.name}" kp="{kp}" kv="{2 * np.sqrt(kp):.1f}" '
        f'ctrlrange="{j.lower} {j.upper}"/>' for j in CHAIN)
    return defaults, "".join(body), actuators


def arm_model_xml(**kwargs) -> str:
    """A model of the arm alone (for IK and tests): the fragments of `arm_mjcf` in a world."""
    defaults, body, actuators = arm_mjcf(**kwargs)
    return (f'<mujoco model="sawyer_arm"><compiler angle="radian"/>'
            f"<default>{defaults}</default><worldbody>{body}</worldbody>"
            f"<actuator>{actuators}</actuator></mujoco>")
