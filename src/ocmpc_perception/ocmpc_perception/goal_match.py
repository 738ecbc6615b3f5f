"""Which goal object is which object on the table, what is wrong with the match, and a picture of
it the user can look at (no rclpy here).

The objects on the table carry ids (the segmentation node's first frame); a goal image shows the
same objects elsewhere. They are matched by appearance (`assign_by_appearance`, the optimal
assignment). A goal is refused when an object on the table has no goal object (the goal photo
misses it) or a goal object matches nothing on the table (an extra object): the planner cannot
push toward it, and guessing would move the wrong object. Two goal objects that both look most
like the same object on the table (similar colours) are still assigned optimally but reported:
the match may be wrong and the picture shows which.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .segmentation import Detection, appearance_cost, assign_by_appearance

# OpenCV hue (0-180) -> a colour name for messages; each name covers hues up to its bound
_HUES = ((8, "red"), (22, "orange"), (35, "yellow"), (80, "green"), (100, "cyan"),
         (130, "blue"), (155, "purple"), (172, "magenta"), (181, "red"))


def colour_name(d: Detection) -> str:
    """A word for the object's colour (grey below a saturation of ~25 %)."""
    rgb = np.asarray(d.colour, float)
    if rgb.max() - rgb.min() < 0.25 * max(rgb.max(), 1.0):
        return "grey"
    return next(name for bound, name in _HUES if d.hue < bound)


def describe(d: Detection, what: str) -> str:
    """`what` (colour, where): where is metres in `base` if known, else view pixels."""
    where = (f"({d.point[0]:.2f}, {d.point[1]:.2f}) m" if np.all(np.isfinite(d.point[:2]))
             else f"pixel ({d.pixel[0]:.0f}, {d.pixel[1]:.0f})")
    return f"{what} ({colour_name(d)}, at {where})"


@dataclass(frozen=True)
class GoalMatch:
    goal_of: list[int | None]  # per table object id: the index of its goal object, None: none
    extra: list[int]  # goal objects matching no table object
    # (table id, matched goal objects that all look most like it)
    contested: list[tuple[int, list[int]]]

    @property
    def usable(self) -> bool:
        """Every table object has a goal and every goal object a table object."""
        return all(g is not None for g in self.goal_of) and not self.extra

    def problems(self, table: list[Detection], goal: list[Detection]) -> list[str]:
        """One sentence per problem, naming the objects."""
        out = [f"{describe(table[i], f'object {i}')} has no goal object"
               for i, g in enumerate(self.goal_of) if g is None]
        out += [f"{describe(goal[j], f'goal object {j}')} matches no object on the table"
                for j in self.extra]
        out += [f"goal objects {', '.join(map(str, js))} all look most like "
                f"{describe(table[i], f'object {i}')}: similar colours, the match may be wrong"
                for i, js in self.contested]
        return out


def match_goal(table: list[Detection], goal: list[Detection]) -> GoalMatch:
    """Match the goal image's objects to the table's objects (ids = list order)."""
    goal_of = assign_by_appearance(table, goal)  # None where the goal shows fewer
    taken = {g for g in goal_of if g is not None}
    extra = [j for j in range(len(goal)) if j not in taken]
    contested: list[tuple[int, list[int]]] = []
    if table and goal:
        nearest = appearance_cost(table, goal).argmin(0)  # per goal object: most alike table id
        for i in range(len(table)):  # (an extra goal object is reported as such, not here)
            alike = [j for j in sorted(taken) if nearest[j] == i]
            if len(alike) > 1:
                contested.append((i, alike))
    return GoalMatch(goal_of, extra, contested)


def draw_goal_match(
    view_rgb: np.ndarray,
    table: list[Detection | None],
    goal: list[Detection],
    match: GoalMatch,
    scale: int = 4,
) -> np.ndarray:
    """The current view (upscaled `scale` times) with each table object circled and labelled by
    id, its goal object as a cross with an arrow from the object to it; goal objects without a
    table object and table objects without a goal drawn in red. Pixels are view pixels of both
    images (the goal image's view has the same pixel grid)."""
    img = cv2.resize(view_rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    to_px = lambda d: tuple(int(v) for v in (np.asarray(d.pixel) + 0.5) * scale)  # noqa: E731
    red, green, gold = (230, 30, 30), (0, 190, 0), (255, 200, 0)
    font = cv2.FONT_HERSHEY_SIMPLEX
    contested = {i for i, _ in match.contested}
    for j in match.extra:
        cv2.drawMarker(img, to_px(goal[j]), red, cv2.MARKER_TILTED_CROSS, 22, 2)
        cv2.putText(img, f"g{j}?", to_px(goal[j]), font, 0.5, red, 1, cv2.LINE_AA)
    for i, (d, g) in enumerate(zip(table, match.goal_of)):
        colour = red if g is None else (gold if i in contested else green)
        if g is not None:
            cv2.drawMarker(img, to_px(goal[g]), colour, cv2.MARKER_CROSS, 22, 2)
            if d is not None:
                cv2.arrowedLine(img, to_px(d), to_px(goal[g]), colour, 2, tipLength=0.12)
        if d is not None:
            cv2.circle(img, to_px(d), 12, colour, 2)
            cv2.putText(img, str(i) if g is not None else f"{i}: no goal",
                        tuple(np.add(to_px(d), (14, -10))), font, 0.5, colour, 1, cv2.LINE_AA)
    return img
