"""The MPC loop core (paper Fig. 2): plan with CEM over the forward model, execute the first push,
observe, re-estimate the state with the tracker (prediction -> correction), replan.

No rclpy and no simulator here: `ObjectCentricMPC` takes images and returns pushes, so the same
object runs inside the planner node and in in-process benchmarks. Locations are given only at
the start and for the goal (`start`); afterwards only images (`observe`).
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass, field

import numpy as np
import torch

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.image_tensor import rgb_to_tensor
from ocmpc_core.keep_out import KeepOut, shorten_strokes, stroke_clearance
from ocmpc_core.model_view import require_view_camera
from ocmpc_core.push_envelope import PushEnvelope, PushRejected
from ocmpc_models.correction_model import CorrectionModel
from ocmpc_models.forward_model import ForwardModel, ForwardModelConfig, ObjectStates
from ocmpc_perception.segmentation import SegmentationConfig, object_mask
from ocmpc_perception.tracker import ObjectTracker, TrackerConfig

from .background_compile import BackgroundCompile, run_compile_child
from .cem import CEMConfig, CEMResult, CrossEntropyPlanner
from .fast_rollout import SEVERAL_OBJECTS, CompiledOrEager, RolloutCost, behind_cost, warm_up
from .table_plane import (
    TablePlane,
    cost_unless_blocked,
    object_extents_px,
    occupancy,
    starts_on_objects,
)
from .tracked_state import TrackedState


@dataclass(frozen=True)
class MPCConfig:
    cem: CEMConfig = field(default_factory=CEMConfig)
    feature_weight: float = 100.0  # the paper's lambda
    # "final": the paper's cost on the H-th predicted state; "all_steps" (default): summed over the
    # horizon, which prefers plans whose first (executed) push already makes progress
    # (docs/results.md)
    horizon_cost: str = "all_steps"
    centre_height_m: float = 0.035  # image centres are lifted to this plane above the table
    table_z: float = 0.0
    warm_start: bool = True
    finger_clearance_px: int = 2  # a first push may not start on an object (grown by this much)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    # Stalls: after `stall_steps` plans in a row whose estimate came no closer to the goal than the
    # best so far (by `stall_progress_px`, summed over objects), plan with `stall_cem`, a wider
    # search, until the estimate improves again; 0: never. Two objects in each other's way need
    # it (docs/results.md); a progressing episode keeps the paper's cheaper search.
    stall_steps: int = 3
    stall_progress_px: float = 1.0
    stall_cem: CEMConfig = field(default_factory=lambda: CEMConfig(samples=400, iterations=5))
    # "fast": the CEM scores samples through `RolloutCost` (the same function, rearranged; see
    # fast_rollout.py); "eager": through `ForwardModel.predict` as trained (the reference path)
    rollout: str = "fast"
    compile: bool = False  # torch.compile the fast rollout (falls back to eager if it cannot)
    # objects the finger must not touch (indices in the goal's object order): every push of a
    # sampled sequence keeps `keep_out_radius_m` from their predicted centres (ocmpc_core.keep_out)
    # or the sequence is out; the search's starts are drawn around the other objects only
    keep_out: tuple[int, ...] = ()
    keep_out_radius_m: float = 0.07
    # sampled sequences keep this much more than the executors' radius: the best plans lie on the
    # radius and the estimate of a shoved object is 2-4 mm off, so the executors (which check its
    # true place) refused ~4 pushes an `indirect` episode without it (docs/interaction.md)
    keep_out_margin_m: float = 0.01
    # sampled strokes are cut where they would enter the radius (+ margin) of a keep-out object's
    # estimate, so pushes aimed at it (a tool driven into it) go as far as they may rather than
    # being thrown away (docs/interaction.md)
    shorten_strokes: bool = True
    # the objects whose goals the cost counts (empty: all); the others are tools, free to end
    # anywhere (the episode's `goal_objects` says the same for "done")
    goal_objects: tuple[int, ...] = ()
    # with goal_objects: this weight times each tool's squared distance to the pose from which
    # it would push a goal object straight to its goal (`fast_rollout.behind_cost`); where only
    # a tool can move a goal object, the goal cost alone is flat until a shove is predicted
    tool_weight: float = 0.3

    def __post_init__(self) -> None:
        if any(int(k) < 0 for k in self.keep_out) or not self.keep_out_radius_m > 0 \
                or self.keep_out_margin_m < 0:
            raise ValueError(f"keep_out must be object indices >= 0, keep_out_radius_m positive "
                             f"and keep_out_margin_m >= 0, got {self.keep_out}, "
                             f"{self.keep_out_radius_m} and {self.keep_out_margin_m}")
        if self.horizon_cost not in ("final", "all_steps"):
            raise ValueError(
                f"horizon_cost must be 'final' or 'all_steps', got {self.horizon_cost!r}"
            )
        if not self.tool_weight >= 0:
            raise ValueError(f"tool_weight must be >= 0, got {self.tool_weight}")
        if self.rollout not in ("fast", "eager"):
            raise ValueError(f"rollout must be 'fast' or 'eager', got {self.rollout!r}")


class ObjectCentricMPC(TrackedState):
    def __init__(
        self,
        model: ForwardModel,
        camera: CameraModel,
        envelope: PushEnvelope,
        correction: CorrectionModel | None = None,
        config: MPCConfig | None = None,
        seed: int = 0,
        tracker_config: TrackerConfig | None = None,
        device: str = "cpu",
        compile_gate: BackgroundCompile | None = None,
    ) -> None:
        """`compile_gate`: a compile in the background (`compile_in_background`); plans run eager
        until it is ready. One made with `start=False` starts after this MPC's first plan (the
        compiler holds the GIL most of the time and would slow the first plan ~2x)."""
        self.device = torch.device(device)
        require_view_camera(camera, model.config.image_size)
        # BatchNorms folded into the encoder's convolutions: the same features, faster
        self.model = model.to(self.device).for_planning()
        self.camera, self.envelope = camera, envelope
        self.config = config or MPCConfig()
        self.cem = CrossEntropyPlanner(envelope, self.config.cem, seed)
        self.stall_cem = CrossEntropyPlanner(envelope, self.config.stall_cem, seed + 1)
        self.best_distance_px, self.stalled_plans = float("inf"), 0
        self.tracker = ObjectTracker(correction, tracker_config or TrackerConfig(associate=False))
        self.goal: ObjectStates | None = None
        self.image: np.ndarray | None = None
        self.last: CEMResult | None = None
        self.radius_px: torch.Tensor | None = None  # (1, N) object extents for the tool term
        c = self.config
        self.plane = TablePlane(camera, c.centre_height_m, c.table_z)
        self.fast = RolloutCost(
            model.dynamics, self.plane.homography(), c.feature_weight, c.horizon_cost,
            trace_centres=bool(c.keep_out),
        ).to(self.device)
        self.fast_cost = CompiledOrEager(self.fast, compile=c.compile, gate=compile_gate)
        self._encoded: tuple | None = None  # (image key, b, (state, occupancy)) of the last plan

    # ---- geometry ------------------------------------------------------------------------------
    def pixels_to_metres(self, b_px: np.ndarray) -> np.ndarray:
        return self.plane.pixels_to_metres(b_px)

    def pushes_to_pixels(self, pushes_m: torch.Tensor) -> torch.Tensor:
        return self.plane.pushes_to_pixels(pushes_m, self.device)

    def estimated_distances_m(self) -> np.ndarray:
        """Per object: the current estimate's distance to its goal (metres): what decides
        "done".
        """
        return np.linalg.norm(
            self.pixels_to_metres(self.tracker.b) - self.pixels_to_metres(self.goal_pixels()),
            axis=1,
        )

    # ---- the loop ------------------------------------------------------------------------------
    @torch.no_grad()
    def start(
        self, rgb: np.ndarray, centres_px: np.ndarray, goal_rgb: np.ndarray, goal_px: np.ndarray
    ) -> None:
        """The known locations: the objects' centres now and in the goal image (same object
        order).
        """
        centres_px, goal_px = np.asarray(centres_px, float), np.asarray(goal_px, float)
        if centres_px.shape != goal_px.shape:
            raise ValueError(f"goal has {len(goal_px)} object(s), the scene {len(centres_px)}")
        self._keep_out_indices(len(goal_px)), self._goal_weight(len(goal_px))  # in range?
        mask = torch.ones(1, len(goal_px), dtype=torch.bool, device=self.device)
        self.goal = self.model.encode(
            rgb_to_tensor(goal_rgb, self.device),
            torch.from_numpy(goal_px).float()[None].to(self.device),
            mask,
        )
        self.tracker.initialise(rgb, centres_px)
        self.image, self.last = rgb, None
        self.radius_px = self._object_radii(rgb, centres_px, goal_rgb, goal_px)
        self.best_distance_px, self.stalled_plans = float("inf"), 0

    def _object_radii(self, rgb: np.ndarray, centres_px: np.ndarray, goal_rgb: np.ndarray,
                      goal_px: np.ndarray) -> torch.Tensor | None:
        """(1, N) each object's extent (px) for the tool term (`object_extents_px`), None
        without one; objects are rigid, so it is kept for the episode."""
        c = self.config
        if not (c.tool_weight and c.goal_objects):
            return None
        radii = object_extents_px(object_mask(rgb, c.segmentation), centres_px,
                                  object_mask(goal_rgb, c.segmentation), goal_px)
        return torch.from_numpy(radii).float()[None].to(self.device)

    @torch.no_grad()
    def plan(self, batched: bool = True) -> tuple[np.ndarray, np.ndarray, CEMResult]:
        """Best next push ((2, 2) metres [start, end]), the predicted centres after it (px), the
        CEM record.

        `batched=False` rolls each sample out on its own (a plain Python loop): the benchmark's
        baseline.
        """
        if self.goal is None:
            raise RuntimeError("MPC.plan called before start")
        state, occupied = self._current_state()
        radius = self.radius_px
        goal, lam = self.goal, self.config.feature_weight
        fast = self.config.rollout == "fast" and batched
        mask = state.mask.to(state.f.dtype)
        keep = self._keep_out_indices(state.b.shape[1])
        weight = self._goal_weight(state.b.shape[1])
        tool = (None if weight is None or not self.config.tool_weight
                else self.config.tool_weight * (1 - weight))

        def score(pushes_m: torch.Tensor) -> torch.Tensor:
            """(S,) the goal cost of the sequences' rollouts, inf for those that pass a keep-out
            object."""
            if fast:
                goals = (goal.b, goal.f, *(() if weight is None else (weight,)),
                         *(() if tool is None else (tool, radius)))
                out = self.fast_cost(pushes_m, state.b, state.f, mask, *goals)
                c, trace = out if keep else (out, None)
            else:
                px = self.pushes_to_pixels(pushes_m)
                rollouts = ([self.model.predict(state.expand(len(px)), px)] if batched else
                            [self.model.predict(state, px[i : i + 1]) for i in range(len(px))])
                c = torch.cat([rollout_cost(states) for states in rollouts])
                # the centres before each push: now, then after each predicted push
                trace = torch.cat([torch.stack([state.b.expand(len(r[0].b), -1, -1)]
                                               + [s.b for s in r[:-1]], 1)
                                   for r in rollouts]) if keep else None
            if keep:
                c = torch.where(self._touches_keep_out(pushes_m, trace[:, :, keep]),
                                torch.full_like(c, float("inf")), c)
            return c

        def distance(s: ObjectStates) -> torch.Tensor:
            if weight is not None:
                per_object = ((s.b - goal.b) ** 2).sum(2) + lam * ((s.f - goal.f) ** 2).sum(2)
                behind = 0 if tool is None else behind_cost(s.b, goal.b, weight, tool, radius)
                return (weight * per_object).sum(1) + behind
            return ((s.b - goal.b) ** 2).sum((1, 2)) + lam * ((s.f - goal.f) ** 2).sum((1, 2))

        def rollout_cost(states: list[ObjectStates]) -> torch.Tensor:
            return (sum(distance(s) for s in states) if self.config.horizon_cost == "all_steps"
                    else distance(states[-1]))

        def cost(pushes_m: torch.Tensor) -> torch.Tensor:
            # the executor cannot lower the finger onto an object: a sequence whose first push
            # starts on one does nothing, so it is not rolled out (a third of the samples)
            pushes_m = pushes_m.to(self.device)
            blocked = starts_on_objects(occupied, self.pushes_to_pixels(pushes_m[:, :1]))
            return cost_unless_blocked(blocked, score, pushes_m)

        mean = (
            self.cem.warm_start(self.last)
            if (self.last is not None and self.config.warm_start)
            else None
        )
        anchors = self.pixels_to_metres(self.tracker.b)
        anchors = anchors[[i for i in range(len(anchors)) if i not in keep]]  # starts: not there
        cfg = self.config
        repair = None
        if keep and cfg.shorten_strokes:  # cut against the estimate now, once per plan
            repair = cut_at_keep_out(self.keep_out().centres_m,
                                     cfg.keep_out_radius_m + cfg.keep_out_margin_m)
        result = self._search().plan(cost, anchors=anchors, mean=mean, repair=repair)
        self.last = result
        if self.fast_cost.gate is not None:  # a gate not started yet starts after the first plan
            self.fast_cost.gate.start()
        push = result.actions[0]
        if keep:  # scored against the estimate, checked again as the executor will check it
            try:
                self.keep_out().check(push[0], push[1])
            except PushRejected as e:
                raise RuntimeError(f"the best push breaks the keep-out: {e}") from None
        push_px = self.pushes_to_pixels(torch.from_numpy(push))[None]
        if fast:
            predicted, _ = self.fast.dynamics(state.b, state.f, mask, push_px)
        else:
            predicted = self.model.step(state, push_px).b
        return push, predicted[0].cpu().numpy(), result

    def _goal_weight(self, n_objects: int) -> torch.Tensor | None:
        """(1, N): 1 for the objects whose goals count, 0 for tools; None when all count."""
        if not self.config.goal_objects:
            return None
        if max(self.config.goal_objects) >= n_objects or min(self.config.goal_objects) < 0:
            raise ValueError(f"goal_objects {self.config.goal_objects} out of range for a goal "
                             f"of {n_objects} object(s)")
        w = torch.zeros(1, n_objects, device=self.device)
        w[0, list(self.config.goal_objects)] = 1.0
        return w

    def _keep_out_indices(self, n_objects: int) -> list[int]:
        keep = sorted({int(k) for k in self.config.keep_out})
        if keep and keep[-1] >= n_objects:
            raise ValueError(f"keep_out names object {keep[-1]}, but the goal has {n_objects}")
        return keep

    def keep_out(self) -> KeepOut:
        """The keep-out objects where the estimate has them now (what the executor checks)."""
        keep = self._keep_out_indices(len(self.tracker.b))
        return KeepOut(self.pixels_to_metres(self.tracker.b[keep]), self.config.keep_out_radius_m,
                       tuple(f"object {k}" for k in keep))

    def _touches_keep_out(self, pushes_m: torch.Tensor, centres_px: torch.Tensor) -> torch.Tensor:
        """(S,) bool: whether any push of a sequence passes within the keep-out radius (and the
        planning margin) of a keep-out object's centre before that push. pushes_m (S, H, 2, 2);
        centres_px (S, H, K, 2), predicted."""
        S, H, K = centres_px.shape[:3]
        centres_m = self.pixels_to_metres(centres_px.reshape(-1, 2).cpu().numpy())
        p = pushes_m.cpu().numpy()
        gap = stroke_clearance(p[:, :, 0], p[:, :, 1], centres_m.reshape(S, H, K, 2))
        radius = self.config.keep_out_radius_m + self.config.keep_out_margin_m
        return torch.from_numpy((gap < radius).any((1, 2))).to(
            pushes_m.device)

    def _current_state(self) -> tuple[ObjectStates, torch.Tensor]:
        """The encoded current state and the occupancy map, computed once per image and estimate
        (a replan from the same observation reuses them)."""
        b_np = self.tracker.b
        image_key = (self.image.shape, zlib.crc32(np.ascontiguousarray(self.image)))
        if self._encoded is not None:
            key, b_prev, cached = self._encoded
            if key == image_key and np.array_equal(b_prev, b_np):
                return cached
        b = torch.from_numpy(b_np).float()[None].to(self.device)
        state = self.model.encode(
            rgb_to_tensor(self.image, self.device),
            b,
            torch.ones(1, b.shape[1], dtype=torch.bool, device=self.device),
        )
        occupied = occupancy(self.image, self.config.segmentation, self.config.finger_clearance_px)
        self._encoded = (image_key, b_np.copy(), (state, occupied))
        return state, occupied

    def _search(self) -> CrossEntropyPlanner:
        """The paper's CEM, or the wider one while the estimate has stalled."""
        c = self.config
        gaps = np.linalg.norm(self.tracker.b - self.goal_pixels(), axis=1)
        distance = float(gaps[list(c.goal_objects)].sum() if c.goal_objects else gaps.sum())
        if distance < self.best_distance_px - c.stall_progress_px:
            self.best_distance_px, self.stalled_plans = distance, 0
        else:
            self.stalled_plans += 1
        return self.active_cem

    @property
    def active_cem(self) -> CrossEntropyPlanner:
        """The search the next (or last) plan uses: the wider one while stalled."""
        return self.stall_cem if self.widened else self.cem

    @property
    def widened(self) -> bool:
        """Whether the last plan used the wider search."""
        c = self.config
        return bool(c.stall_steps) and self.stalled_plans >= c.stall_steps

    def goal_pixels(self) -> np.ndarray:
        return self.goal.b[0].cpu().numpy()

    @property
    def rollout_path(self) -> str:
        """Which rollout scored the last plan: "compiled", "eager" (the fast rollout uncompiled)
        or "reference" (`ForwardModel.predict`)."""
        return self.fast_cost.last_path if self.config.rollout == "fast" else "reference"


def cut_at_keep_out(centres_m: np.ndarray, radius_m: float):
    """A CEM `repair`: (S, H, 2, 2) sampled pushes (metres) with their strokes cut where they
    would come within `radius_m` of a keep-out centre (K, 2), so a push aimed at a keep-out
    object, e.g. driving a tool into it, goes as far as it may instead of scoring infinity.
    The planner still checks every push against the centres predicted before it."""

    def repair(pushes_m: torch.Tensor) -> torch.Tensor:
        p = pushes_m.numpy().copy()
        p[..., 1, :] = shorten_strokes(p[..., 0, :], p[..., 1, :], centres_m, radius_m)
        return torch.from_numpy(p).to(pushes_m.dtype)

    return repair


def searches_of(config: MPCConfig) -> list[tuple[int, int]]:
    """(samples, horizon) of every search `config` runs: the paper's and the wider one."""
    return sorted({(c.samples, c.horizon) for c in (config.cem, config.stall_cem)})


def goal_terms_of(config: MPCConfig) -> int:
    """How many optional goal arguments `config`'s plans pass to the rollout (`warm_up`)."""
    if not config.goal_objects:
        return 0
    return 3 if config.tool_weight else 1


def objects_of(config: MPCConfig) -> tuple[int, ...]:
    """The object counts whose rollout graphs `config`'s plans can need (`warm_up`): one object
    and several, or only several where the config names an object beyond the first (`start`
    refuses a goal with fewer objects than that)."""
    named = (*config.keep_out, *config.goal_objects)
    return (SEVERAL_OBJECTS,) if named and max(named) >= 1 else (1, SEVERAL_OBJECTS)


def warm_up_options(config: MPCConfig) -> dict:
    """`warm_up`'s arguments for `config`'s plans (after the network and the feature size)."""
    return {"searches": searches_of(config), "horizon_cost": config.horizon_cost,
            "objects": objects_of(config), "trace_centres": bool(config.keep_out),
            "goal_terms": goal_terms_of(config)}


def compile_rollout(model: ForwardModel, config: MPCConfig, device: str = "cpu") -> str:
    """Compile the fast rollout for every search `config` will run, blocking (before a first plan
    that must not wait); returns a line for the log."""
    t0 = time.perf_counter()
    ok = warm_up(model.dynamics, model.config.feature_dim, device=device,
                 **warm_up_options(config))
    if not ok:
        return "torch.compile is unavailable here: planning runs eager (slower, same plans)"
    return f"planning rollout compiled in {time.perf_counter() - t0:.1f} s"


def compile_in_background(model: ForwardModel, config: MPCConfig, device: str = "cpu",
                          start: bool = True) -> BackgroundCompile | None:
    """Compile the fast rollout for every search `config` will run on a thread of its own (now,
    or at `start()` with `start=False`): pass the result as `ObjectCentricMPC(compile_gate=...)`,
    which plans eager until it is ready. None where `config.compile` is off."""
    if not config.compile:
        return None

    def warm() -> bool:
        _warm_cache_in_subprocess(model.config, config, device)
        return warm_up(model.dynamics, model.config.feature_dim, device=device,
                       **warm_up_options(config))

    return BackgroundCompile(warm, start=start)


def _warm_cache_in_subprocess(model_config, config: MPCConfig, device: str) -> bool:
    """Compile the same graphs first in a child process, with a randomly initialised model of
    the same shapes (the compiled code takes the weights as inputs, so it does not depend on
    their values): that fills inductor's on-disk cache, and the compile in this process is then
    mostly cache hits (here ~9 s instead of ~50 s), holding this process's GIL, which the
    planner's eager plans need meanwhile, that much shorter. False if the child failed (the
    compile here then does all the work)."""
    import json
    from dataclasses import asdict

    job = {"model": asdict(model_config), "device": device, **warm_up_options(config)}
    return run_compile_child(["-m", "ocmpc_planner.mpc", json.dumps(job)], timeout_s=900)


if __name__ == "__main__":  # the child of `_warm_cache_in_subprocess`
    import json
    import os
    import sys

    # the cell's nodes come first: lowest CPU priority (inherited by the compiler's g++ runs)
    os.nice(19)

    job = json.loads(sys.argv[1])
    net = ForwardModel(ForwardModelConfig(**job["model"])).dynamics
    options = {k: v for k, v in job.items() if k != "model"}
    options["searches"] = [tuple(s) for s in options["searches"]]  # JSON has lists
    options["objects"] = tuple(options["objects"])
    sys.exit(0 if warm_up(net, job["model"]["feature_dim"], **options) else 1)
