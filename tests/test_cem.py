"""CEM on known analytic costs: it finds a quadratic's optimum, stays in the envelope,
warm-starts.
"""

import numpy as np
import torch

from ocmpc_core.push_envelope import PushEnvelope
from ocmpc_planner.cem import CEMConfig, CrossEntropyPlanner

ENV = PushEnvelope()


def quadratic(target: np.ndarray):
    t = torch.as_tensor(target, dtype=torch.float32)  # (H, 2, 2)
    return lambda pushes: ((pushes - t) ** 2).sum(dim=(1, 2, 3))


def test_finds_the_optimum_of_a_quadratic():
    target = np.array([[[0.60, 0.05], [0.63, 0.08]], [[0.70, -0.10], [0.66, -0.12]]])
    planner = CrossEntropyPlanner(
        ENV, CEMConfig(samples=300, elites=20, iterations=8, horizon=2), seed=0
    )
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


def test_a_repair_moves_every_sample_before_it_is_scored_and_refit():
    """`repair` (here: no push may go further right than x = 0.6) sees every sample; the costs,
    the kept samples and the refit Gaussian are those of the repaired pushes."""
    target = np.array([[[0.55, 0.0], [0.65, 0.0]]] * 2)  # beyond the repair's reach
    seen = []

    def repair(pushes: torch.Tensor) -> torch.Tensor:
        seen.append(len(pushes))
        out = pushes.clone()
        out[..., 1, 0] = out[..., 1, 0].clamp(max=0.6)
        return out

    planner = CrossEntropyPlanner(ENV, CEMConfig(samples=100, iterations=4, horizon=2), seed=2)
    result = planner.plan(quadratic(target), repair=repair)
    assert seen == [100] * 4
    assert all((it["samples"][..., 1, 0] <= 0.6 + 1e-9).all() for it in result.history)
    assert result.actions[:, 1, 0].max() <= 0.6 + 1e-9
    assert (result.mean[:, 0] + result.mean[:, 2]).max() <= 0.6 + 1e-6  # refit on what ran


def test_warm_start_lowers_the_cost_after_a_shift():
    target = np.array([[[0.6 + 0.02 * h, 0.0], [0.62 + 0.02 * h, 0.01]] for h in range(6)])
    config = CEMConfig(samples=60, elites=6, iterations=2, horizon=5)
    first = CrossEntropyPlanner(ENV, config, seed=2).plan(quadratic(target[:5]))
    shifted = quadratic(target[1:6])
    cold = [CrossEntropyPlanner(ENV, config, seed=s).plan(shifted).cost for s in range(5)]
    mean = CrossEntropyPlanner(ENV, config).warm_start(first)
    warm = [
        CrossEntropyPlanner(ENV, config, seed=s).plan(shifted, mean=mean).cost for s in range(5)
    ]
    assert np.mean(warm) < np.mean(cold), (warm, cold)


def test_starts_are_drawn_near_the_objects_first():
    anchors = np.array([[0.5, -0.15], [0.8, 0.15]])
    planner = CrossEntropyPlanner(ENV, CEMConfig(iterations=1), seed=3)
    result = planner.plan(lambda p: torch.zeros(len(p)), anchors=anchors)
    samples = result.history[0]["samples"]
    chains = int(round(planner.config.chain_fraction * len(samples)))
    # every push of the independent samples, and the first of each chain (the rest follow it)
    starts = np.concatenate([samples[: len(samples) - chains, :, 0].reshape(-1, 2),
                             samples[len(samples) - chains :, 0, 0]])
    nearest = np.min(np.linalg.norm(starts[:, None] - anchors[None], axis=-1), axis=1)
    assert np.median(nearest) < 0.06


def test_a_non_greedy_plan_appears_where_the_greedy_push_collides():
    """Disc world: object A must reach a goal behind object B without moving B. Pushing A straight
    at its goal shoves B away; CEM over a 5-push horizon must find a plan that goes around.
    """
    from ocmpc_models.analytic_model import AnalyticModel

    radius, finger = 0.02, 0.01
    a0, b0, goal_a = np.array([0.52, 0.0]), np.array([0.62, 0.0]), np.array([0.72, 0.0])
    pusher = AnalyticModel(contact_radius_px=radius + finger)  # works in any unit: metres here

    def rollout(pushes: torch.Tensor) -> torch.Tensor:
        S = len(pushes)
        pos = torch.tensor(np.stack([a0, b0]), dtype=torch.float32).expand(S, 2, 2).clone()
        mask = torch.ones(S, 2, dtype=torch.bool)
        for h in range(pushes.shape[1]):
            pos = pusher.step_b(pos, mask, pushes[:, h])
            gap = pos[:, 1] - pos[:, 0]
            dist = torch.linalg.norm(gap, dim=-1, keepdim=True).clamp(min=1e-9)
            overlap = (2 * radius - dist).clamp(min=0)
            pos[:, 1] = pos[:, 1] + gap / dist * overlap  # A shoves B out of its way
        return pos

    goal = torch.tensor(np.stack([goal_a, b0]), dtype=torch.float32)
    cost = lambda pushes: ((rollout(pushes) - goal) ** 2).sum((1, 2))  # noqa: E731
    greedy = torch.tensor(
        [[[0.52 - 0.03 + 0.05 * h, 0.0], [0.52 + 0.02 + 0.05 * h, 0.0]] for h in range(5)]
    )[None]
    planner = CrossEntropyPlanner(
        ENV, CEMConfig(samples=400, elites=20, iterations=6, horizon=5), seed=0
    )
    result = planner.plan(cost, anchors=np.stack([a0, b0]))
    plan = torch.as_tensor(result.actions, dtype=torch.float32)[None]
    b_moved_greedy = float(torch.linalg.norm(rollout(greedy)[0, 1] - goal[1]))
    b_moved_plan = float(torch.linalg.norm(rollout(plan)[0, 1] - goal[1]))
    assert b_moved_greedy > 0.02  # the greedy straight push displaces B
    assert result.cost < float(cost(greedy)[0])
    assert b_moved_plan < 0.5 * b_moved_greedy, (b_moved_plan, b_moved_greedy)
    first = result.actions[0]
    print(
        f"CEM first push {first.round(3).tolist()}, B moved {b_moved_plan:.3f} m vs greedy "
        f"{b_moved_greedy:.3f} m"
    )


def test_chained_samples_start_each_push_where_the_one_before_ended():
    anchors = np.array([[0.6, 0.0]])
    config = CEMConfig(samples=100, iterations=1, horizon=4, chain_fraction=0.5)
    result = CrossEntropyPlanner(ENV, config, seed=4).plan(
        lambda p: torch.zeros(len(p)), anchors=anchors)
    samples = result.history[0]["samples"]  # (S, H, 2, 2)
    continued = np.linalg.norm(samples[:, 1:, 0] - samples[:, :-1, 1], axis=-1).max(1) < 1e-6
    inside = np.array([all(ENV.x_min < x < ENV.x_max and ENV.y_min < y < ENV.y_max
                           for x, y in seq.reshape(-1, 2)) for seq in samples])
    # the last half are chains (those that stay off the envelope's edge, where clipping bends
    # them, continue exactly); the first half are drawn push by push and do not
    assert continued[50:][inside[50:]].all() and inside[50:].sum() > 25
    assert not continued[:50].any()
    lengths = np.linalg.norm(samples[50:, :, 1] - samples[50:, :, 0], axis=-1)
    assert np.allclose(lengths[inside[50:]], ENV.max_length_m, atol=1e-5)


def test_a_chain_reaches_a_goal_no_single_push_sequence_of_independent_starts_finds():
    # one object pushed in a line: the cost is where the finger ends, 20 cm away from a start
    # that must lie on the object; chains find the straight stroke far more often
    anchors = np.array([[0.55, -0.10]])
    goal = torch.tensor([0.55 + 0.20, -0.10])

    def cost(pushes: torch.Tensor) -> torch.Tensor:
        on_object = torch.linalg.norm(pushes[:, 0, 0] - torch.tensor([0.55, -0.10]), dim=-1)
        continued = torch.linalg.norm(pushes[:, 1:, 0] - pushes[:, :-1, 1], dim=-1).sum(1)
        return (torch.linalg.norm(pushes[:, -1, 1] - goal, dim=-1) + on_object + continued)

    def best(fraction: float) -> float:
        config = CEMConfig(samples=200, iterations=1, horizon=4, chain_fraction=fraction)
        return float(np.median([CrossEntropyPlanner(ENV, config, seed=s).plan(
            cost, anchors=anchors).cost for s in range(5)]))

    assert best(0.5) < 0.5 * best(0.0)
