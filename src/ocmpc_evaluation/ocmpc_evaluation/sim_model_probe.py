"""`ros2 run ocmpc_evaluation sim_model_probe`: how far would a perfect model get on `indirect`?

The planner's CEM (`CrossEntropyPlanner`, chains and warm starts as ocmpc has them) with the
simulator itself as the forward model: every sampled push sequence is rolled out in MuJoCo from
the world's true state (`mujoco.rollout`, one thread per core), scored by ocmpc's cost (the goal
objects' squared distance to their goals after every push of the horizon), and a sequence whose
finger passes within the keep-out radius plus ocmpc's planning margin of a keep-out object's
simulated centre before a push scores infinity. The world executes the best first push (refused,
as the executors refuse it, if it comes within the radius of the object's true centre) and the
loop replans from the true state: a ceiling for any learned model under the same search and the
same keep-out geometry, as `analytic_oracle` is for the greedy baseline. Run ocmpc with the same
search (`benchmark --samples S --horizon H --stall-steps 0`) to compare.

A rolled-out push is the cell's own (`PushCell.push`): the finger glides at the cell's push speed
at its pushing height, is parked, and the objects settle (here a fixed number of steps, then more
for a sample still moving, instead of stopping the step its objects come to rest). A push whose
stroke stays a finger's radius clear of every object's bounding circle, or whose start lies on an
object (the cell does not lower the finger there), moves nothing and is not simulated.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from .measurement_doc import MeasurementLog

SETTLE_STEPS = 40  # settling steps every rolled-out push gets; a sample still moving gets more
REST_SPEED = 2e-3  # as PushCell.settle: at rest when no joint moves faster


class SimulatedPushes:
    """Push sequences rolled out in MuJoCo from a state of `cell`'s world (not the world itself:
    its own MjData per thread)."""

    def __init__(self, cell, threads: int = 2) -> None:
        import mujoco

        self.mujoco, self.cell, m = mujoco, cell, cell.model
        self.datas = [mujoco.MjData(m) for _ in range(threads)]
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.qpos0, self.qvel0 = 1, 1 + m.nq  # the state's layout: time, qpos, qvel, ...
        self.qadr = np.array(cell.object_qpos_addresses)
        cfg = cell.config
        self.z_push = cfg.table_z + cfg.finger_clearance_m
        self.step_m = cfg.push_speed_mps * m.opt.timestep
        self.max_settle = int(cfg.settle_time_s / m.opt.timestep)
        self.park = np.asarray(cfg.park_xyz, dtype=np.float64)
        self.reach = np.array([o.bounding_radius for o in cell.objects]) + cfg.finger_radius_m
        self.pushes_simulated = 0

    def state(self) -> np.ndarray:
        """The world's state now (what `costs` rolls out from)."""
        x = np.zeros(self.mujoco.mj_stateSize(self.cell.model, self.spec))
        self.mujoco.mj_getState(self.cell.model, self.cell.data, x, self.spec)
        return x

    def poses(self, states: np.ndarray) -> np.ndarray:
        """(S, N, 3) x, y, yaw of every object in each of `states` (S, nstate)."""
        q = states[:, self.qpos0:][:, self.qadr[:, None] + np.arange(7)]  # (S, N, 7)
        w, qx, qy, qz = (q[..., 3 + i] for i in range(4))
        yaw = np.arctan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        return np.concatenate([q[..., :2], yaw[..., None]], axis=-1)

    def _starts_on_object(self, poses: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """(S,) whether the finger at each start would touch an object (`PushCell.occupied`)."""
        from ocmpc_sim_bridge.push_cell import on_footprint

        r, objects = self.cell.config.finger_radius_m, self.cell.objects
        return np.array([on_footprint(objects, p, xy, r) for p, xy in zip(poses, starts)],
                        dtype=bool)

    def push(self, states: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """States (S, nstate) after one push each [starts (S, 2) -> ends (S, 2)]."""
        from mujoco import rollout

        from ocmpc_core.keep_out import stroke_clearance

        out = states.copy()
        poses = self.poses(states)
        gap = stroke_clearance(starts, ends, poses[:, :, :2])  # (S, N)
        moves = (gap < self.reach).any(1) & ~self._starts_on_object(poses, starts)
        idx = np.flatnonzero(moves)
        if len(idx) == 0:
            return out
        lengths = np.linalg.norm(ends[idx] - starts[idx], axis=1)
        n = np.maximum(1, np.ceil(lengths / self.step_m).astype(int))
        steps = int(n.max()) + SETTLE_STEPS
        ctrl = np.tile(self.park, (len(idx), steps, 1))
        j = np.arange(1, steps + 1)[None, :]
        along = (np.minimum(j, n[:, None]) / n[:, None])[..., None]
        stroke = starts[idx, None] + (ends[idx] - starts[idx])[:, None] * along
        gliding = j <= n[:, None]
        ctrl[gliding, :2], ctrl[gliding, 2] = stroke[gliding], self.z_push
        m, mocap = self.cell.model, self.mujoco.mjtState.mjSTATE_MOCAP_POS
        final = rollout.rollout(m, self.datas, states[idx], ctrl, control_spec=mocap)[0][:, -1]
        moving = np.abs(final[:, self.qvel0:self.qvel0 + m.nv]).max(1) >= REST_SPEED
        if moving.any() and self.max_settle > SETTLE_STEPS:
            rest = np.tile(self.park, (int(moving.sum()), self.max_settle - SETTLE_STEPS, 1))
            final[moving] = rollout.rollout(m, self.datas, final[moving], rest,
                                            control_spec=mocap)[0][:, -1]
        self.pushes_simulated += len(idx)
        out[idx] = final
        return out

    def costs(self, state: np.ndarray, pushes_m: np.ndarray, goal_xy: np.ndarray,
              goal_objects: list[int], keep_out: list[int], clearance_m: float,
              tool_weight: float = 0.0) -> np.ndarray:
        """(S,) ocmpc's cost of each sequence (S, H, 2, 2) rolled out from `state`: the goal
        objects' squared distances (m^2) summed over the horizon; infinity where a push comes
        within `clearance_m` of a keep-out object's centre before it.

        `tool_weight` > 0 adds, per push, that weight times ocmpc's `behind_cost`: each other
        object's (a tool's) squared distance to the pose from which it would push a goal object
        straight to its goal, a cost that is not flat before a shove (MPCConfig.tool_weight)."""
        from ocmpc_core.keep_out import stroke_clearance

        S, H = pushes_m.shape[:2]
        states = np.tile(state, (S, 1))
        cost, dead = np.zeros(S), np.zeros(S, dtype=bool)
        for h in range(H):
            starts, ends = pushes_m[:, h, 0], pushes_m[:, h, 1]
            if keep_out:
                centres = self.poses(states)[:, keep_out, :2]
                dead |= (stroke_clearance(starts, ends, centres) < clearance_m).any(1)
            live = np.flatnonzero(~dead)
            states[live] = self.push(states[live], starts[live], ends[live])
            xy = self.poses(states)[:, :, :2]
            cost += ((xy[:, goal_objects] - goal_xy[goal_objects]) ** 2).sum((1, 2))
            if tool_weight:
                cost += tool_weight * self._behind(xy, goal_xy, goal_objects)
        return np.where(dead, np.inf, cost)

    def _behind(self, xy: np.ndarray, goal_xy: np.ndarray, goal_objects: list[int]) -> np.ndarray:
        """(S,) ocmpc's `behind_cost` (m^2) of the objects at `xy` (S, N, 2), with the objects'
        bounding radii."""
        import torch

        from ocmpc_planner.fast_rollout import behind_cost

        goal_weight = np.zeros((1, xy.shape[1]))
        goal_weight[0, goal_objects] = 1.0
        radii = (self.reach - self.cell.config.finger_radius_m)[None]
        t = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float64))  # noqa: E731
        return behind_cost(t(xy), t(goal_xy[None]), t(goal_weight), t(1 - goal_weight),
                           t(radii)).numpy()


def run_episode(cell, scenario, cem_config, steps: int, stop_m: float, margin_m: float,
                seed: int, threads: int, tool_weight: float = 0.0, cut: bool = False) -> dict:
    """One closed-loop episode planned with the simulator as the model, from the cell's start;
    `cut`: sampled strokes end at the keep-out radius + margin, as ocmpc's `shorten_strokes`."""
    import torch

    from ocmpc_core.keep_out import KeepOut
    from ocmpc_planner.cem import CrossEntropyPlanner
    from ocmpc_planner.mpc import cut_at_keep_out

    from .benchmark import keep_out_radius_m

    sim = SimulatedPushes(cell, threads)
    planner = CrossEntropyPlanner(cell.config.envelope, cem_config, seed)
    goal_xy = scenario.goal[:, :2]
    goals = list(scenario.goal_objects) or list(range(scenario.n_objects))
    keep = list(scenario.keep_out)
    radius = keep_out_radius_m(cell, scenario)
    start_xy = cell.poses()[:, :2]
    farthest, refused, pushes, last = np.zeros(len(start_xy)), 0, 0, None
    t0 = time.perf_counter()

    def distance() -> float:
        return float(np.linalg.norm(cell.poses()[goals, :2] - goal_xy[goals], axis=1).max())

    initial = distance()
    while pushes < steps and distance() >= stop_m:
        state = sim.state()
        anchors = cell.poses()[[i for i in range(scenario.n_objects) if i not in keep], :2]

        def cost(p: torch.Tensor) -> torch.Tensor:
            return torch.from_numpy(sim.costs(state, p.numpy(), goal_xy, goals, keep,
                                              radius + margin_m, tool_weight))

        mean = None if last is None else planner.warm_start(last)
        repair = (cut_at_keep_out(cell.poses()[keep, :2], radius + margin_m)
                  if keep and cut else None)
        last = planner.plan(cost, anchors=anchors, mean=mean, repair=repair)
        push, pushes = last.actions[0], pushes + 1
        true_keep = cell.poses()[keep, :2]
        if keep and not KeepOut(true_keep, radius).clear(push[0], push[1]):
            refused += 1
        elif np.isfinite(last.cost):
            cell.push(push[0], push[1])
        farthest = np.maximum(farthest, np.linalg.norm(cell.poses()[:, :2] - start_xy, axis=1))
    final = distance()
    return {"seed": scenario.seed, "initial_m": initial, "final_m": final, "pushes": pushes,
            "refused": refused, "success_2cm": final < 0.02, "success_5cm": final < 0.05,
            "moved_m": farthest.tolist(), "wall_s": time.perf_counter() - t0,
            "simulated_pushes": sim.pushes_simulated}


def main(argv: list[str] | None = None) -> None:
    from ocmpc_planner.cem import CEMConfig

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="indirect")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=500, help="first scenario seed (dev: 500-)")
    ap.add_argument("--steps", type=int, default=60, help="push budget per episode")
    ap.add_argument("--samples", type=int, default=100)
    ap.add_argument("--horizon", type=int, default=3)
    ap.add_argument("--iterations", type=int, default=CEMConfig.iterations)
    ap.add_argument("--margin-m", type=float, default=0.01, help="ocmpc's keep-out margin")
    ap.add_argument("--stop-m", type=float, default=0.01)
    ap.add_argument("--tool-weight", type=float, default=0.0,
                    help="weight of the tools' distance to their pushing poses (0: ocmpc's cost)")
    ap.add_argument("--cut", action="store_true",
                    help="end sampled strokes at the keep-out radius (ocmpc's shorten_strokes) "
                         "instead of dropping them")
    ap.add_argument("--threads", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--json", default=None, help="write every episode to this file")
    ap.add_argument("--doc", default=None, help="also write the results into this markdown page")
    a = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    from ocmpc_sim_bridge.push_cell import PushCell

    from .results_report import wilson_interval
    from .scenarios import make_scenario

    cem = CEMConfig(samples=a.samples, horizon=a.horizon, iterations=a.iterations)
    log = MeasurementLog("sim_model_probe", f"`{a.scenario}` planned with the simulator as the "
                         f"model (a ceiling), tool weight {a.tool_weight}"
                         + (", strokes cut at the keep-out radius" if a.cut else ""), argv,
                         section=f"sim_model_probe_tool{a.tool_weight:g}{'_cut' if a.cut else ''}")
    cell, rows = PushCell(), []
    for seed in range(a.seed, a.seed + a.episodes):
        scenario = make_scenario(cell, a.scenario, seed, 0.225)
        rows.append(run_episode(cell, scenario, cem, a.steps, a.stop_m, a.margin_m, seed,
                                a.threads, a.tool_weight, a.cut))
        r = rows[-1]
        print(f"seed {seed}: {r['initial_m']:.3f} -> {r['final_m']:.3f} m in {r['pushes']} "
              f"pushes ({r['refused']} refused), {r['wall_s']:.0f} s", flush=True)
    ok = sum(r["success_2cm"] for r in rows)
    lo, hi = wilson_interval(ok, len(rows))
    log.print(f"{a.scenario}, seeds {a.seed}-{a.seed + a.episodes - 1}, CEM {a.samples} samples x "
              f"{a.horizon} pushes x {a.iterations} iterations, keep-out margin {a.margin_m} m, "
              f"tool weight {a.tool_weight}{', strokes cut' if a.cut else ''}:")
    log.print(f"  success 2 cm {ok}/{len(rows)} = {100 * ok / len(rows):.0f} % "
              f"(95 %: {100 * lo:.0f}-{100 * hi:.0f} %), 5 cm "
              f"{100 * np.mean([r['success_5cm'] for r in rows]):.0f} %; final distance median "
              f"{np.median([r['final_m'] for r in rows]):.3f} m; pushes "
              f"{np.mean([r['pushes'] for r in rows]):.1f}, refused "
              f"{np.mean([r['refused'] for r in rows]):.1f} an episode; per-object largest "
              f"displacement median "
              + " / ".join(f"{v:.3f}" for v in np.median([r["moved_m"] for r in rows], axis=0))
              + f" m; {np.mean([r['wall_s'] for r in rows]) / 60:.1f} min an episode")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"args": vars(a), "episodes": rows}, f, indent=1, default=float)
    log.write(a.doc)


if __name__ == "__main__":
    main()
