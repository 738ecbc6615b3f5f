"""CEM on known analytic costs: it finds a quadratic's optimum, stays in the envelope, warm-starts."""
import numpy as np
import torch
from ocmpc_planner.cem import CEMConfig, CrossEntropyPlanner
from ocmpc_planner.push_envelope import PushEnvelope

ENV = PushEnvelope()


def quadratic(target: np.ndarray):
    t = torch.as_tensor(target, dtype=torch.float32)  # (H, 2, 2)
    return lambda pushes: ((pushes - t) ** 2).sum(dim=(1, 2, 3))


def test_finds_the_optimum_of_a_quadratic():
    target = np.array([[[0.60, 0.05], [0.63, 0.08]], [[0.70, -0.10], [0.66, -0.12]]])
    planner = CrossEntropyPlanner(ENV, CEMConfig(samples=300, elites=20, iterations=8, horizon=2), seed=0)
    result = planner.plan(quadratic(target))
    assert np.abs(result.actions - target).max() < 0.01, result.actions
    assert result.history[-1]["costs"].min() < 0.01 * result.history[0]["costs"].min()


def test_samples_never_leave_the_envelope():
    # the optimum lies outside the table: every sample must still be a legal push
    target = np.array([[[1.5, 0.9], [1.7, 0.9]]] * 3)
    planner = CrossEntropyPlanner(ENV, CEMConfig(horizon=3), seed=1)
    result = planner.plan(quadratic(target), anchors=np.array([[0.6, 0.0]]))
    for it in result.history:
        for seq in it["samples"]:
            for start, end in seq:
                ENV.check(start, end)


def test_warm_start_lowers_the_cost_after_a_shift():
    target = np.array([[[0.6 + 0.02 * h, 0.0], [0.62 + 0.02 * h, 0.01]] for h in range(6)])
    config = CEMConfig(samples=60, elites=6, iterations=2, horizon=5)
    first = CrossEntropyPlanner(ENV, config, seed=2).plan(quadratic(target[:5]))
    shifted = quadratic(target[1:6])
    cold = [CrossEntropyPlanner(ENV, config, seed=s).plan(shifted).cost for s in range(5)]
    mean = CrossEntropyPlanner(ENV, config).warm_start(first)
    warm = [CrossEntropyPlanner(ENV, config, seed=s).plan(shifted, mean=mean).cost for s in range(5)]
    assert np.mean(warm) < np.mean(cold), (warm, cold)


def test_starts_are_drawn_near_the_objects_first():
    anchors = np.array([[0.5, -0.15], [0.8, 0.15]])
    planner = CrossEntropyPlanner(ENV, CEMConfig(iterations=1), seed=3)
    result = planner.plan(lambda p: torch.zeros(len(p)), anchors=anchors)
    starts = result.history[0]["samples"][:, :, 0].reshape(-1, 2)
    nearest = np.min(np.linalg.norm(starts[:, None] - anchors[None], axis=-1), axis=1)
    assert np.median(nearest) < 0.06
