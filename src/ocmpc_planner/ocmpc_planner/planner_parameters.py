"""The planner node's ROS parameters in one table: declared with ranges, read into the cores'
configs.

A parameter helper like `envelope_parameters`: it needs a Node (rclpy), so it is kept apart from
the pure cores; the parameter table in docs/interfaces.md lists the same names and defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from ocmpc_core.envelope_parameters import (
    declare_keep_out_radius,
    declare_push_envelope,
    object_indices,
)
from ocmpc_core.node_runtime import (
    declare_push_subscribers,
    declare_push_timeout,
    declare_torch_threads,
    float_range,
    int_range,
)
from ocmpc_core.push_envelope import PushEnvelope

from .cem import CEMConfig
from .episode import EpisodeConfig
from .mpc import MPCConfig


@dataclass(frozen=True)
class PlannerSettings:
    forward_model: str  # weights: a path stem or a name shipped in share/ocmpc_planner/models
    mpc: MPCConfig
    episode: EpisodeConfig
    envelope: PushEnvelope
    seed: int
    device: str
    push_subscribers: int  # the episode starts once this many have matched /ocmpc/push


def declare_planner_parameters(node: Node) -> PlannerSettings:
    """Declare every planner parameter (refusing out-of-range values) and return their values."""
    cem, ep = CEMConfig(), EpisodeConfig()
    declare = node.declare_parameter
    declare(
        "forward_model",
        "forward_in",
        ParameterDescriptor(
            description="forward-model weights: a path stem or a name shipped in "
            "share/ocmpc_planner/models"
        ),
    )
    declare("samples", cem.samples, int_range("CEM samples S", 2, 100000))
    declare("elites", cem.elites, int_range("CEM elites K", 1, 10000))
    declare("iterations", cem.iterations, int_range("CEM iterations tau", 1, 100))
    declare("horizon", cem.horizon, int_range("planning horizon H", 1, 50))
    declare("chain_fraction", cem.chain_fraction, float_range(
        "share of the CEM's samples around the objects that are chained pushes (each starts "
        "where the one before it ended)", 0.0, 1.0))
    wide = MPCConfig().stall_cem
    declare("stall_steps", MPCConfig.stall_steps, int_range(
        "plans without progress before the wider search (0: never)", 0, 1000))
    declare("stall_samples", wide.samples, int_range("wider search: CEM samples", 2, 100000))
    declare("stall_iterations", wide.iterations, int_range("wider search: iterations", 1, 100))
    declare(
        "feature_weight",
        MPCConfig.feature_weight,
        float_range("cost weight lambda of features", 0.0, 1e6),
    )
    declare(
        "horizon_cost",
        MPCConfig.horizon_cost,
        ParameterDescriptor(
            description="'all_steps' (distance summed over the horizon) or 'final' (the paper's "
            "H-th state only)"
        ),
    )
    declare(
        "success_m",
        ep.success_m,
        float_range("done when the estimate has every object this close to its goal", 0.001, 1.0),
    )
    declare("max_steps", ep.max_steps, int_range("push budget", 1, 10000))
    declare("seed", 0, int_range("CEM seed", 0, 2**31 - 1))
    declare("device", "cpu", ParameterDescriptor(description="torch device: cpu or cuda[:k]"))
    push_timeout_s = declare_push_timeout(node, "observe the next frame and replan")
    declare(
        "max_plan_failures",
        ep.max_plan_failures,
        int_range(
            "consecutive plans with non-finite model output before the episode ends as failed",
            1,
            1000,
        ),
    )
    declare("on_disagreement", ep.on_disagreement, ParameterDescriptor(
        description="when the estimate says done but a detection disagrees by more than "
                    "success_m: keep_planning or reinitialise (from the detections)"))
    declare("done_needs_detections", True, ParameterDescriptor(
        description="declare done only on a frame whose detections agree with the estimate"))
    declare("rollout", MPCConfig.rollout, ParameterDescriptor(
        description="'fast' (the forward model's rollout rearranged, same outputs) or 'eager' "
                    "(the model as trained: the reference)"))
    declare("compile", True, ParameterDescriptor(
        description="torch.compile the fast rollout on a background thread from the first "
                    "plan on (~1.5 min on a 2-core CPU); plans run eager until it is ready, then "
                    "compiled (same pushes); stays eager where it cannot compile"))
    push_subscribers = declare_push_subscribers(
        node, 1, "the executor, plus one per recorder or monitor that must see every push")
    # one intra-op thread: the cores are shared with the camera, perception and the arm, and a
    # parallel region whose other thread is descheduled waits (measured in the demo graph on 2
    # cores, eager plans: one thread 160 ms median, torch's default of two 1.1-1.2 s; compiled
    # plans unloaded: the same with one or two)
    declare_torch_threads(node, 1)
    envelope = declare_push_envelope(node)
    declare("keep_out", "", ParameterDescriptor(
        description="objects the finger must not touch, as comma-separated indices in the goal's "
                    "object order (e.g. '1'; empty: none): no push passes within "
                    "keep_out_radius_m of them; published on /ocmpc/keep_out for the executors",
        read_only=True))
    declare("goal_objects", "", ParameterDescriptor(
        description="the objects whose goals count (cost and done), comma-separated indices; "
                    "the others are tools that may end anywhere (empty: all count)",
        read_only=True))
    keep_out_radius_m = declare_keep_out_radius(node)
    declare("keep_out_margin_m", MPCConfig.keep_out_margin_m, float_range(
        "plans keep this much more than keep_out_radius_m from a keep-out object's estimate (the "
        "executors check its true place)", 0.0, 0.5))
    declare("shorten_strokes", MPCConfig.shorten_strokes, ParameterDescriptor(
        description="sampled strokes end where they would come within keep_out_radius_m + "
                    "keep_out_margin_m of a keep-out object's estimate (false: such samples "
                    "are dropped)"))
    declare("tool_weight", MPCConfig.tool_weight, float_range(
        "with goal_objects: weight of each tool's squared distance to the pose from which it "
        "would push a goal object straight to its goal (0: off)", 0.0, 100.0))
    p = lambda n: node.get_parameter(n).value  # noqa: E731
    device = str(p("device"))
    if device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise ValueError(f"device '{device}' asked for but torch sees no CUDA device")
    mpc = MPCConfig(
        cem=CEMConfig(
            samples=p("samples"),
            elites=p("elites"),
            iterations=p("iterations"),
            horizon=p("horizon"),
            chain_fraction=p("chain_fraction"),
        ),
        feature_weight=p("feature_weight"),
        horizon_cost=str(p("horizon_cost")),
        stall_steps=p("stall_steps"),
        stall_cem=CEMConfig(samples=p("stall_samples"), elites=p("elites"),
                            iterations=p("stall_iterations"), horizon=p("horizon"),
                            chain_fraction=p("chain_fraction")),
        rollout=str(p("rollout")),
        compile=bool(p("compile")) and str(p("rollout")) == "fast",
        keep_out=object_indices(p("keep_out"), "keep_out"),
        keep_out_radius_m=keep_out_radius_m,
        keep_out_margin_m=p("keep_out_margin_m"),
        shorten_strokes=bool(p("shorten_strokes")),
        goal_objects=object_indices(p("goal_objects"), "goal_objects"),
        tool_weight=p("tool_weight"),
    )
    episode = EpisodeConfig(p("success_m"), p("max_steps"), p("max_plan_failures"),
                            push_timeout_s, str(p("on_disagreement")),
                            done_needs_detections=bool(p("done_needs_detections")),
                            goal_objects=mpc.goal_objects)
    return PlannerSettings(str(p("forward_model")), mpc, episode, envelope, int(p("seed")), device,
                           push_subscribers)


# applied while the planner runs: the next plan searches with them (`apply_cem_parameter`)
CEM_RUNTIME = ("samples", "elites", "iterations")


def apply_cem_parameter(settings: PlannerSettings, controller, name: str,
                        value: object) -> tuple[PlannerSettings, str | None]:
    """A runtime set of the CEM's samples / elites / iterations: the settings for later episodes
    and the running episode's controller (`controller.cem`, if any) take it from the next plan;
    (the settings unchanged, why) if the combination is invalid (elites > samples)."""
    try:
        cem = replace(settings.mpc.cem, **{name: int(value)})
        stall = settings.mpc.stall_cem
        if name == "elites":
            stall = replace(stall, elites=cem.elites)
    except ValueError as exc:
        return settings, f"{name} {value} refused: {exc}"
    settings = replace(settings, mpc=replace(settings.mpc, cem=cem, stall_cem=stall))
    if controller is not None and hasattr(controller, "cem"):
        controller.cem.config, controller.stall_cem.config = cem, stall
    return settings, None
