"""Benchmark scenarios (paper section 4.2): start and goal configurations ~15 push lengths apart.

`one_object`, `two_objects`, `three_objects` and `four_objects` move every object `distance_m`
(= ratio x the longest push) in a random direction; `obstacle` is the subset of two-object
scenarios in which the other object lies on the straight path of the first to its goal, so a
greedy straight push would shove it (both objects move, so a shoved one can be pushed back on its
own way). `around` is the paper's harder subset: the mover's straight path to its goal passes
through the blocker, and the blocker's goal is where it stands, so the plan must go around it and
success needs the blocker back within the threshold of its start. `indirect` needs a model of
interaction: object 1 (B) must move 10-15 cm (its own range, not `distance_m`) but the finger may
not touch it (a keep-out object), so only object 0 (A), pushed into it, can move it. A starts a
few cm behind B; it is a tool: the goal image shows it where it starts, its goal does not count
(`Scenario.goal_objects`), and only B is scored. Goals keep each object's yaw
(the task is position; the success metric measures position only). Every scenario is a pure
function of (kind, seed, distance, shapes): the same seed gives the same episode for every method.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ocmpc_sim_bridge.push_cell import PushCell, circles_apart

SCENARIOS = ("one_object", "two_objects", "obstacle", "three_objects", "four_objects", "around",
             "indirect")
INDIRECT_DISTANCE_M = (0.10, 0.15)  # how far B's goal is from its start in `indirect`
OBJECTS = {"one_object": 1, "three_objects": 3, "four_objects": 4}  # the others: 2


@dataclass(frozen=True)
class Scenario:
    kind: str
    seed: int
    shapes: tuple[str, ...]
    start: np.ndarray  # (N, 3) x, y, yaw
    goal: np.ndarray  # (N, 3)
    radii: np.ndarray  # (N,) bounding radii (m)
    keep_out: tuple[int, ...] = ()  # objects the finger must not touch
    goal_objects: tuple[int, ...] = ()  # objects whose goals count (cost, success); empty: all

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


def _indirect(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray,
              radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """B (1): a start and a goal 10-15 cm away. A (0): a start 3-8 cm clear of B on the side
    away from B's goal (within 60 degrees of straight behind), its goal where it starts (A is a
    tool: its goal is not scored and the planners are told it does not count)."""
    start, goal = np.empty((2, 2)), np.empty((2, 2))
    start[1] = rng.uniform(lo[1], hi[1])
    angle = rng.uniform(-np.pi, np.pi)
    goal[1] = start[1] + rng.uniform(*INDIRECT_DISTANCE_M) * np.array([np.cos(angle),
                                                                        np.sin(angle)])
    behind = angle + np.pi + rng.uniform(-np.pi / 3, np.pi / 3)
    gap = radii.sum() + rng.uniform(0.03, 0.08)
    start[0] = start[1] + gap * np.array([np.cos(behind), np.sin(behind)])
    goal[0] = start[0]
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
        elif kind == "indirect":
            start, goal = _indirect(rng, lo, hi, radii)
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
        roles = {"keep_out": (1,), "goal_objects": (1,)} if kind == "indirect" else {}
        return Scenario(kind, seed, tuple(shapes), settled, goal_poses, radii, **roles)
    raise RuntimeError(
        f"no {kind} layout with goals {distance_m:.3f} m away fits the workspace "
        f"(seed {seed}, bounding radii {np.round(radii, 3).tolist()} m)"
    )
