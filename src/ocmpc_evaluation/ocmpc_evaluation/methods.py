"""The benchmark's methods in one registry: each name with what it plans with (weights), how its
controller is built, and whether it sees the true state; the CLI's choices and help, the weight
checks before a run and the episode log's digests all read it.

Adding a method is one entry here (and its weights in `WEIGHTS` if it has new ones).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Weights:
    config_field: str  # the BenchmarkConfig field holding its path (stem)
    package: str  # the package shipping it in share/<package>/models
    model_class: str  # the class that loads it


WEIGHTS: dict[str, Weights] = {
    "forward_in": Weights("forward_model", "ocmpc_planner", "ForwardModel"),
    "forward_no_in": Weights("no_in_model", "ocmpc_planner", "ForwardModel"),
    "forward_in_small": Weights("forward_small_model", "ocmpc_planner", "ForwardModel"),
    "forward_no_in_small": Weights("no_in_small_model", "ocmpc_planner", "ForwardModel"),
    "correction": Weights("correction_model", "ocmpc_perception", "CorrectionModel"),
    "imp_plan": Weights("implicit_model", "ocmpc_planner", "ImplicitForwardModel"),
    "imp_inv": Weights("inverse_model", "ocmpc_planner", "ImplicitForwardModel"),
    "flow": Weights("flow_model", "ocmpc_planner", "FlowModel"),
    "flow_gt": Weights("flow_gt_model", "ocmpc_planner", "FlowModel"),
}


class ModelBank:
    """The benchmark's weights, each loaded on first use (a worker running only baselines loads
    none)."""

    def __init__(self, config) -> None:
        self.config, self._loaded = config, {}

    def stem(self, name: str) -> Path:
        """Where the weights `name` are read from."""
        from ocmpc_models.weights_file import resolve_weights

        w = WEIGHTS[name]
        return resolve_weights(getattr(self.config, w.config_field), w.package)

    def digests(self, methods: list[str]) -> dict[str, str]:
        """sha256 (first 16 hex digits) of each weights file the methods plan with; raises
        WeightsError naming the first one missing."""
        import hashlib

        from ocmpc_models.weights_file import weights_paths

        names = sorted({n for m in methods for n in METHODS[m].weights})
        return {n: hashlib.sha256(weights_paths(self.stem(n))[0].read_bytes()).hexdigest()[:16]
                for n in names}

    def get(self, name: str):
        if name not in self._loaded:
            from ocmpc_models.correction_model import CorrectionModel
            from ocmpc_models.flow_model import FlowModel
            from ocmpc_models.forward_model import ForwardModel
            from ocmpc_models.implicit_model import ImplicitForwardModel

            classes = {c.__name__: c for c in (CorrectionModel, FlowModel, ForwardModel,
                                                ImplicitForwardModel)}
            self._loaded[name] = classes[WEIGHTS[name].model_class].load(self.stem(name))
        return self._loaded[name]


@dataclass(frozen=True)
class Setting:
    """What every controller is built over."""

    camera: object  # the controller's CameraModel (the model view's)
    envelope: object  # the cell's PushEnvelope
    mpc: object  # MPCConfig
    seed: int
    bank: ModelBank
    config: object  # BenchmarkConfig


def _object_centric(forward: str, correction: str | None) -> Callable[[Setting], object]:
    def build(s: Setting):
        from ocmpc_perception.tracker import TrackerConfig
        from ocmpc_planner.mpc import ObjectCentricMPC

        return ObjectCentricMPC(
            s.bank.get(forward), s.camera, s.envelope,
            None if correction is None else s.bank.get(correction), s.mpc, s.seed,
            tracker_config=TrackerConfig(associate=s.config.associate))
    return build


def _greedy(s: Setting):
    from ocmpc_planner.baselines.greedy_push import GreedyPushConfig, GreedyPushPlanner

    keep = {"keep_out": s.mpc.keep_out, "keep_out_radius_m": s.mpc.keep_out_radius_m}
    return GreedyPushPlanner(s.camera, s.envelope, s.bank.get("correction"),
                             GreedyPushConfig(**keep))


def _implicit_plan(s: Setting):
    from ocmpc_planner.baselines.implicit_mpc import ImplicitMPC

    return ImplicitMPC(s.bank.get("imp_plan"), s.camera, s.envelope, s.mpc, s.seed)


def _implicit_inverse(s: Setting):
    from ocmpc_planner.baselines.implicit_inverse import ImplicitInverse

    return ImplicitInverse(s.bank.get("imp_inv"), s.camera, s.envelope, s.mpc)


def _flow(weights: str) -> Callable[[Setting], object]:
    def build(s: Setting):
        from ocmpc_planner.baselines.flow_mpc import FlowMPC

        return FlowMPC(s.bank.get(weights), s.camera, s.envelope, s.mpc, s.seed,
                       device=s.config.device)
    return build


@dataclass(frozen=True)
class Method:
    summary: str  # one line for --help and the docs
    weights: tuple[str, ...]  # the WEIGHTS it plans with
    build: Callable[[Setting], object]  # its controller (a PushController)
    oracle: bool = False  # observes the true centres every step (a ceiling, not a method)
    on_device: bool = False  # its controller runs on --device (a GPU task on a Ray cluster)


METHODS: dict[str, Method] = {
    "ocmpc": Method("the paper's: Interaction Network forward model + correction, CEM",
                    ("forward_in", "correction"), _object_centric("forward_in", "correction")),
    "analytic": Method("greedy pushes through each object's centre toward its goal (tracked)",
                       ("correction",), _greedy),
    "analytic_oracle": Method("the greedy pushes from the true centres every step (a ceiling)",
                              ("correction",), _greedy, oracle=True),
    "no_interaction": Method("ocmpc with the forward model trained without message passing",
                             ("forward_no_in", "correction"),
                             _object_centric("forward_no_in", "correction")),
    "ocmpc_small": Method("ocmpc with the IN trained on 21x less data (28,500 transitions)",
                          ("forward_in_small", "correction"),
                          _object_centric("forward_in_small", "correction")),
    "no_interaction_small": Method("the w/o-IN ablation trained on the same 28,500 transitions",
                                   ("forward_no_in_small", "correction"),
                                   _object_centric("forward_no_in_small", "correction")),
    "no_correction": Method("ocmpc without the correction model (prediction only)",
                            ("forward_in",), _object_centric("forward_in", None)),
    "imp_plan": Method("the paper's Imp-Plan: an implicit (whole-image) forward model, CEM",
                       ("imp_plan",), _implicit_plan),
    "imp_inv": Method("the paper's Imp-Inv: an implicit inverse model", ("imp_inv",),
                      _implicit_inverse),
    "flow": Method("the paper's Flow baseline: predicted pixel flow, CEM", ("flow",),
                   _flow("flow"), on_device=True),
    "flow_gt": Method("Flow trained on ground-truth flow", ("flow_gt",), _flow("flow_gt"),
                      on_device=True),
}

for _name, _method in METHODS.items():  # a registry error shows at import, not mid-run
    assert set(_method.weights) <= set(WEIGHTS), (_name, _method.weights)
