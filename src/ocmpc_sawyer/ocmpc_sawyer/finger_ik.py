"""Inverse kinematics of the Sawyer's finger tip with mink (differential IK over the MuJoCo model,
joint limits as QP constraints): a tip position with the finger pointing straight down, the roll
about it left free, the redundancy resolved towards a nominal posture.

Solved by iterating mink's QP from a seed (the previous waypoint's solution along a path, so a
stroke is a chain of small steps); a solve that does not bring the tip within `tolerance_m` and the
finger within `tolerance_rad` of vertical is reported unreachable, never returned as a solution.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from .sawyer_kinematics import JOINT_NAMES, arm_model_xml

# A comfortable pose above the middle of the table (x ~0.65 m): elbow up, finger down
NOMINAL = np.array([0.0, -0.6, 0.0, 1.6, 0.0, 0.6, 1.75])


@dataclass(frozen=True)
class IKConfig:
    tolerance_m: float = 1e-3
    tolerance_rad: float = 0.02
    max_iterations: int = 200
    dt: float = 0.05  # integration step of the differential IK (a pseudo-time)
    damping: float = 1e-3
    posture_cost: float = 1e-3


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray  # (7,) joint positions right_j0..right_j6
    reached: bool
    position_error_m: float
    axis_error_rad: float
    iterations: int


class FingerIK:
    """IK on its own copy of the arm model (the simulated cell's model is never touched)."""

    def __init__(
        self, config: IKConfig | None = None, model: mujoco.MjModel | None = None
    ) -> None:
        self.config = config or IKConfig()
        if model is None:
            model = mujoco.MjModel.from_xml_string(arm_model_xml())
        self.model = model
        self.qpos_ids = np.array([self.model.joint(n).qposadr[0] for n in JOINT_NAMES])
        self.configuration = mink.Configuration(self.model)
        self.tip = mink.FrameTask("finger_tip", "site", position_cost=1.0, orientation_cost=0.0)
        self.down = mink.AxisAlignTask("finger_tip", "site", axis=(0.0, 0.0, 1.0), cost=1.0)
        self.down.set_target(np.array([0.0, 0.0, -1.0]))
        self.posture = mink.PostureTask(self.model, cost=self.config.posture_cost)
        q0 = np.zeros(self.model.nq)
        q0[self.qpos_ids] = NOMINAL
        self.posture.set_target(q0)
        self.limits = [mink.ConfigurationLimit(self.model)]

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Finger-tip position (3,) and the finger's axis (3,) in `base` at joint positions q."""
        self._set(q)
        site = self.configuration.data.site("finger_tip")
        return site.xpos.copy(), site.xmat.reshape(3, 3)[:, 2].copy()

    def solve(self, tip_xyz: np.ndarray, seed: np.ndarray | None = None) -> IKResult:
        c = self.config
        self._set(NOMINAL if seed is None else seed)
        target = np.asarray(tip_xyz, dtype=np.float64).reshape(3)
        self.tip.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.identity(), target))
        tasks = [self.tip, self.down, self.posture]
        err_p = err_a = np.inf
        for i in range(1, c.max_iterations + 1):
            v = mink.solve_ik(self.configuration, tasks, c.dt, "daqp", c.damping,
                              limits=self.limits)
            self.configuration.integrate_inplace(v, c.dt)
            tip, axis = self._tip()
            err_p = float(np.linalg.norm(tip - target))
            err_a = float(np.arccos(np.clip(-axis[2], -1.0, 1.0)))
            if err_p < c.tolerance_m and err_a < c.tolerance_rad:
                break
        q = self.configuration.q[self.qpos_ids].copy()
        reached = err_p < c.tolerance_m and err_a < c.tolerance_rad
        return IKResult(q, reached, err_p, err_a, i)

    def _set(self, q: np.ndarray) -> None:
        full = self.configuration.q.copy()
        full[self.qpos_ids] = q
        self.configuration.update(full)

    def _tip(self) -> tuple[np.ndarray, np.ndarray]:
        site = self.configuration.data.site("finger_tip")
        return site.xpos, site.xmat.reshape(3, 3)[:, 2]
