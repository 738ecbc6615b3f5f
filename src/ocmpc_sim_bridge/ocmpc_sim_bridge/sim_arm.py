"""The simulated Sawyer in the push cell: position-controlled joints that follow joint
trajectories through the physics, contacts of its links counted, the finger tip measured.

`SimArm` owns nothing but indices into the cell's MuJoCo model; `PushCell` (robot "sawyer") calls
it. `push` runs a push the way the push executor does on the real cell (finger-tip path -> IK ->
timed joint trajectory), for in-process data collection and benchmarks; the bridge node instead
hands `follow` the trajectories it receives over ROS.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from ocmpc_sawyer.finger_ik import FingerIK
from ocmpc_sawyer.joint_trajectory import TimedPath, check_trajectory
from ocmpc_sawyer.push_execution import park_pose, push_motion
from ocmpc_sawyer.push_path import PushPathConfig
from ocmpc_sawyer.sawyer_kinematics import JOINT_NAMES


@dataclass
class Execution:
    """What happened while following one trajectory."""

    duration_s: float
    link_contacts: int  # sim steps in which an arm link other than the finger touched the table or
    # an object
    tip_at: dict[int, np.ndarray] = field(default_factory=dict)  # point index -> tip xyz there


class SimArm:
    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, ik: FingerIK) -> None:
        self.model, self.data, self.ik = model, data, ik
        self.qpos = np.array([model.joint(n).qposadr[0] for n in JOINT_NAMES])
        self.dofs = np.array([model.joint(n).dofadr[0] for n in JOINT_NAMES])
        self.actuators = np.array([model.actuator(f"{n}_servo").id for n in JOINT_NAMES])
        self.tip_site = model.site("finger_tip").id
        finger = model.geom("finger").id
        arm_bodies = {model.body(f"right_l{i}").id for i in range(7)}
        arm_bodies |= {model.body("right_arm_base_link").id, model.body("right_hand").id}
        # per geom: an arm link other than the finger (a lookup table: contacts are checked
        # every physics step, and a Python loop over them was 60 % of a simulated push)
        self.is_link = np.array([model.geom_bodyid[g] in arm_bodies and g != finger
                                 for g in range(model.ngeom)], dtype=bool)
        # position servos: force = kp (ctrl - q) - kv qdot; ctrl = q* + (kv / kp) v* makes it a PD
        # on the velocity error too (the velocity feed-forward a trajectory controller applies)
        self.lead_s = -model.actuator_biasprm[self.actuators, 2] / model.actuator_gainprm[
            self.actuators, 0]
        self.park_q = park_pose(ik)
        self.active: tuple | None = None  # (TimedPath, {step: point index}, hold s) tracked
        self.elapsed_s, self.execution = 0.0, Execution(0.0, 0)

    def q(self) -> np.ndarray:
        return self.data.qpos[self.qpos].copy()

    def tip(self) -> np.ndarray:
        return self.data.site_xpos[self.tip_site].copy()

    def place(self, q: np.ndarray) -> None:
        """Teleport the arm to q, at rest, its servos holding there (a reset, not a motion)."""
        self.data.qpos[self.qpos] = q
        self.data.qvel[self.dofs] = 0.0
        self.data.ctrl[self.actuators] = q
        mujoco.mj_forward(self.model, self.data)

    def begin(self, times_s: np.ndarray, positions: np.ndarray, hold_s: float = 0.3,
              names: list[str] = JOINT_NAMES) -> None:
        """Accept a trajectory from the current joint positions (checked first, as a controller
        would: TrajectoryRejected, nothing moves); `advance` then tracks it."""
        start = self.q()
        check_trajectory(list(names), times_s, positions, start)
        path = TimedPath(times_s, np.asarray(positions, float), start)
        dt = self.model.opt.timestep  # physics step -> index of the point reached there
        marks = {int(round(t / dt)): i for i, t in enumerate(path.ts[1:])}
        self.active = (path, marks, hold_s)
        self.elapsed_s, self.execution = 0.0, Execution(float(path.ts[-1]) + hold_s, 0)

    def hold(self) -> None:
        """Stop following: the servos hold where the joints are now (a controller aborting or
        cancelling a goal)."""
        self.data.ctrl[self.actuators] = self.q()
        self.active = None

    def advance(self, seconds: float) -> bool:
        """Step the physics `seconds` along the active trajectory (servo targets with velocity
        feed-forward); True once it and its hold are over (or none is active)."""
        if self.active is None:
            return True
        path, marks, hold = self.active
        m, d, ex = self.model, self.data, self.execution
        dt, t_end = m.opt.timestep, float(path.ts[-1])
        for _ in range(max(1, int(round(seconds / dt)))):
            step = int(round(self.elapsed_s / dt))
            q_ref, v_ref = path.at(self.elapsed_s)
            d.ctrl[self.actuators] = q_ref + self.lead_s * v_ref
            mujoco.mj_step(m, d)
            self.elapsed_s += dt
            ex.link_contacts += self._link_touching()
            if step in marks:
                ex.tip_at[marks[step]] = self.tip()
            if self.elapsed_s >= t_end + hold - 1e-9:
                self.active = None
                return True
        return False

    def follow(self, times_s: np.ndarray, positions: np.ndarray, hold_s: float = 0.3) -> Execution:
        """Track a whole trajectory through the physics, then hold its last point for `hold_s`."""
        self.begin(times_s, positions, hold_s)
        self.advance(float(times_s[-1]) + hold_s)
        return self.execution

    def push(self, start_xy, end_xy, table_z: float, config: PushPathConfig,
             speed_ratio: float) -> tuple[Execution, tuple[int, int]]:
        """A push as the push executor runs it, then back to the park pose. Raises Unreachable
        (nothing moved) when a waypoint has no IK solution. Returns the execution and the
        indices of the stroke's first and last points in it."""
        times, q_path, stroke = push_motion(self.ik, start_xy, end_xy, self.q(), self.park_q,
                                            table_z, config, speed_ratio)
        return self.follow(times, q_path), stroke

    def _link_touching(self) -> int:
        """1 if an arm link touches something that is not the arm in this step, else 0."""
        if self.data.ncon == 0:
            return 0
        link = self.is_link[self.data.contact.geom]  # (ncon, 2)
        return int(np.any(link[:, 0] != link[:, 1]))
