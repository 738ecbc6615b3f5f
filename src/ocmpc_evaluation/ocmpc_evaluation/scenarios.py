"""Benchmark scenarios (paper section 4.2): start and goal configurations ~15 push lengths apart.

`one_object`, `two_objects`, `three_objects` and `four_objects` move every object `distance_m`
(= ratio x the longest push) in a random direction; `obstacle` is the subset of two-object
scenarios in which the other object lies on the straight path of the first to its goal, so a
greedy straight push would shove it (both objects move, so a shoved one can be pushed back on its
own way). `around` is the paper's harder subset: the mover's straight path to its goal passes
through the blocker, and the blocker's goal is where it stands, so the plan must go around it and
success needs the blocker back within the threshold of its start. Goals keep each object's yaw
(the task is position; the success metric measures position only). Every scenario is a pure
function of (kind, seed, distance, shapes): the same seed gives the same episode for every method.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ocmpc_sim_bridge.push_cell import PushCell, circles_apart

SCENARIOS = ("one_object", "two_objects", "obstacle", "three_objects", "four_objects", "around")
OBJECTS = {"one_object": 1, "three_objects": 3, "four_objects": 4}  # the others: 2


@dataclass(frozen=True)
class Scenario:
    kind: str
    seed: int
    shapes: tuple[str, ...]
    start: np.ndarray  # (N, 3) x, y, yaw
    goal: np.ndarray  # (N, 3)
    radii: np.ndarray  # (N,) bounding radii (m)

    @property
    def n_objects(self) -> int:
        return len(self.start)

    def distances_m(self) -> np.ndarray:
        return np.linalg.norm(self.goal[:, :2] - self.start[:, :2], axis=1)


def blocks_path(
    mover_start: np.ndarray,
    mover_goal: np.ndarray,
    other: np.ndarray,
    reach_m: float,
    middle: tuple[float, float] = (0.2, 0.8),
) -> bool:
    """Whether `other` (xy) lies on the straight path of the mover: within `reach_m` of the
    segment, projecting onto its `middle` part (fractions of the way).
    """
    a, b, p = (np.asarray(v, dtype=np.float64)[:2] for v in (mover_start, mover_goal, other))
    d = b - a
    s = float(np.dot(p - a, d) / max(np.dot(d, d), 1e-12))
    return middle[0] <= s <= middle[1] and float(np.linalg.norm(a + s * d - p)) < reach_m


def _one_by_one(
    rng: np.random.Generator,
    lo: np.ndarray,
    hi: np.ndarray,
    radii: np.ndarray,
    distance_m: float,
    tries: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Starts and goals `distance_m` apart drawn for one object after the other, each kept only
    if it fits beside the ones before; (NaN, NaN) layouts when one does not fit in `tries`."""
    n = len(radii)
    start, goal = np.full((n, 2), np.nan), np.full((n, 2), np.nan)
    for i in range(n):
        for _ in range(tries):
            s = rng.uniform(lo[i], hi[i])
            angle = rng.uniform(-np.pi, np.pi)
            g = s + distance_m * np.array([np.cos(angle), np.sin(angle)])
            start[i], goal[i] = s, g
            if ((g >= lo[i]).all() and (g <= hi[i]).all()
                    and circles_apart(start[: i + 1], radii[: i + 1])
                    and circles_apart(goal[: i + 1], radii[: i + 1])):
                break
        else:
            return np.full((n, 2), np.nan), np.full((n, 2), np.nan)
    return start, goal


def make_scenario(
    cell: PushCell,
    kind: str,
    seed: int,
    distance_m: float,
    shapes: tuple[str, ...] = ("l",),
    tries: int = 20000,
    turn_goals: bool = False,
) -> Scenario:
    """Lay out the cell for this scenario (objects from `seed`) and return it; the cell is left at
    the start.

    `turn_goals`: the goal yaw of every object is drawn at random instead of kept (what a user
    arranging the goal by hand would give; the goal image then also asks for orientations).

    Raises ValueError for an unknown kind and RuntimeError when no layout fits the workspace.
    """
    if kind not in SCENARIOS:
        raise ValueError(f"unknown scenario {kind!r}; choose one of {', '.join(SCENARIOS)}")
    n = OBJECTS.get(kind, 2)
    cell.reset(seed, n_objects=n, shapes=shapes)
    radii = np.array([o.bounding_radius for o in cell.objects])
    env, margin = cell.config.envelope, cell.config.object_margin_m
    lo = np.array([env.x_min, env.y_min])[None] + margin + radii[:, None]
    hi = np.array([env.x_max, env.y_max])[None] - margin - radii[:, None]
    rng = np.random.default_rng([seed, SCENARIOS.index(kind)])
    for _ in range(tries):
        if n > 2:  # object by object: a joint draw of 3-4 fitting layouts is rarely accepted
            start, goal = _one_by_one(rng, lo, hi, radii, distance_m, tries)
        else:
            start = rng.uniform(lo, hi)
            angle = rng.uniform(-np.pi, np.pi, n)
            goal = start + distance_m * np.column_stack([np.cos(angle), np.sin(angle)])
        if kind == "around":
            goal[1] = start[1]  # the blocker stays
        inside = (goal >= lo).all() and (goal <= hi).all()
        if not (inside and circles_apart(start, radii) and circles_apart(goal, radii)):
            continue
        if kind in ("obstacle", "around") and not blocks_path(
            start[0], goal[0], start[1], radii[0] + radii[1]
        ):
            continue
        yaw = rng.uniform(-np.pi, np.pi, n)
        goal_yaw = rng.uniform(-np.pi, np.pi, n) if turn_goals else yaw
        start_poses, goal_poses = np.column_stack([start, yaw]), np.column_stack([goal, goal_yaw])
        cell.reset(seed, n_objects=n, shapes=shapes, poses=start_poses)
        settled = cell.poses()  # objects come to rest a hair away from where they were placed
        return Scenario(kind, seed, tuple(shapes), settled, goal_poses, radii)
    raise RuntimeError(
        f"no {kind} layout with goals {distance_m:.3f} m away fits the workspace "
        f"(seed {seed}, bounding radii {np.round(radii, 3).tolist()} m)"
    )
