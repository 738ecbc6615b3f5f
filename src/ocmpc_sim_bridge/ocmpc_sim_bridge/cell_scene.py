"""Randomly composed table-top objects and the MJCF of the pushing cell that holds them.

Every object is a prism of height h whose footprint is a union of rectangles (L, T, bar) or a
disc (cylinder). The body origin is the footprint's area centroid at mid-height, so the
simulator's body position *is* the object centre the models learn (the paper's b, in metres).
Compositions whose centroid falls outside the footprint are redrawn, so the centre always lies
on the object (as the paper's mask-centre labels do).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SHAPES = ("l", "t", "bar", "cylinder")

# Distinct, saturated colours that stand out from the grey table (RGB in [0, 1]).
PALETTE = np.array(
    [
        [0.85, 0.15, 0.12],  # red
        [0.12, 0.35, 0.85],  # blue
        [0.15, 0.70, 0.20],  # green
        [0.95, 0.80, 0.10],  # yellow
        [0.60, 0.20, 0.75],  # purple
        [0.95, 0.50, 0.05],  # orange
        [0.05, 0.75, 0.80],  # cyan
        [0.90, 0.30, 0.65],  # pink
    ]
)


@dataclass(frozen=True)
class ObjectSpec:
    """One object: footprint parts relative to its centroid, and its physical properties."""

    shape: str
    boxes: tuple[tuple[float, float, float, float], ...]  # (cx, cy, half_x, half_y) per box
    radius: float  # cylinder radius (0 for box shapes)
    height: float
    rgb: tuple[float, float, float]
    mass: float
    friction: float

    @property
    def bounding_radius(self) -> float:
        if self.shape == "cylinder":
            return self.radius
        return max(float(np.hypot(abs(cx) + hx, abs(cy) + hy)) for cx, cy, hx, hy in self.boxes)

    def contains(self, xy_local: np.ndarray, margin: float = 0.0) -> bool:
        """Whether a point (object frame, metres) lies on the footprint, `margin` inside its
        edge.
        """
        x, y = xy_local
        if self.shape == "cylinder":
            return bool(np.hypot(x, y) <= self.radius - margin)
        return any(
            abs(x - cx) <= hx - margin and abs(y - cy) <= hy - margin
            for cx, cy, hx, hy in self.boxes
        )


@dataclass
class ObjectRanges:
    """Sampling ranges (metres, kg) for object composition; defaults suit a 5 mm/px overhead
    view.
    """

    long_arm: tuple[float, float] = (0.05, 0.09)
    short_arm: tuple[float, float] = (0.045, 0.075)
    width: tuple[float, float] = (0.025, 0.035)
    radius: tuple[float, float] = (0.022, 0.035)
    height: tuple[float, float] = (0.03, 0.04)
    mass: tuple[float, float] = (0.1, 0.3)
    friction: tuple[float, float] = (0.4, 0.8)
    centroid_margin: float = 0.004
    colours: np.ndarray = field(default_factory=lambda: PALETTE.copy())


def _centred(
    rects: list[tuple[float, float, float, float]],
) -> tuple[tuple[float, float, float, float], ...]:
    """Shift non-overlapping rectangles (x0, y0, x1, y1) so their area centroid is the origin."""
    areas = np.array([(x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in rects])
    centres = np.array([((x0 + x1) / 2, (y0 + y1) / 2) for x0, y0, x1, y1 in rects])
    centroid = (areas[:, None] * centres).sum(0) / areas.sum()
    return tuple(
        (float(c[0] - centroid[0]), float(c[1] - centroid[1]), (x1 - x0) / 2, (y1 - y0) / 2)
        for c, (x0, y0, x1, y1) in zip(centres, rects)
    )


def _footprint(shape: str, rng: np.random.Generator, r: ObjectRanges):
    u = lambda lim: float(rng.uniform(*lim))  # noqa: E731 - tiny local sampler
    if shape == "l":
        a, b, w1, w2 = u(r.long_arm), u(r.short_arm), u(r.width), u(r.width)
        side = 1.0 if rng.random() < 0.5 else -1.0  # L or its mirror image (J)
        rects = [(0.0, 0.0, a, w1), (0.0, w1, w2, b)]
        rects = [
            (x0, min(side * y0, side * y1), x1, max(side * y0, side * y1))
            for x0, y0, x1, y1 in rects
        ]
        return _centred(rects), 0.0
    if shape == "t":
        a, b, w1, w2 = u(r.long_arm), u(r.short_arm), u(r.width), u(r.width)
        return _centred([(-a / 2, 0.0, a / 2, w1), (-w2 / 2, w1, w2 / 2, b)]), 0.0
    if shape == "bar":
        a, w = u(r.long_arm), u(r.width)
        return _centred([(0.0, 0.0, a, w)]), 0.0
    if shape == "cylinder":
        return (), u(r.radius)
    raise ValueError(f"unknown shape '{shape}' (known: {', '.join(SHAPES)})")


def sample_objects(
    rng: np.random.Generator,
    n_objects: int,
    shapes: tuple[str, ...] = ("l",),
    ranges: ObjectRanges | None = None,
) -> list[ObjectSpec]:
    """Draw `n_objects` objects, shapes uniformly from `shapes`, colours distinct across
    objects.
    """
    r = ranges or ObjectRanges()
    unknown = [s for s in shapes if s not in SHAPES]
    if unknown or not shapes:
        raise ValueError(f"unknown shapes {unknown or shapes!r} (known: {', '.join(SHAPES)})")
    if not 1 <= n_objects <= len(r.colours):
        raise ValueError(f"n_objects must be in [1, {len(r.colours)}], got {n_objects}")
    colours = rng.permutation(len(r.colours))[:n_objects]
    specs = []
    for k in range(n_objects):
        shape = shapes[int(rng.integers(len(shapes)))]
        for _ in range(100):
            boxes, radius = _footprint(shape, rng, r)
            spec = ObjectSpec(
                shape,
                boxes,
                radius,
                float(rng.uniform(*r.height)),
                tuple(float(c) for c in r.colours[colours[k]]),
                float(rng.uniform(*r.mass)),
                float(rng.uniform(*r.friction)),
            )
            if spec.contains(np.zeros(2), margin=r.centroid_margin):
                break
        else:
            raise RuntimeError(
                f"could not compose a '{shape}' whose centre lies on it; check ObjectRanges"
            )
        specs.append(spec)
    return specs


def _object_xml(k: int, spec: ObjectSpec, table_z: float) -> str:
    r, g, b = spec.rgb
    common = (
        f'rgba="{r:.3f} {g:.3f} {b:.3f} 1" friction="{spec.friction:.3f} 0.005 0.0001" '
        f'contype="3" conaffinity="3" condim="4"'
    )
    hz = spec.height / 2
    if spec.shape == "cylinder":
        geoms = [
            f'<geom name="obj{k}_g0" type="cylinder" size="{spec.radius:.4f} {hz:.4f}" '
            f'mass="{spec.mass:.4f}" {common}/>'
        ]
    else:
        areas = np.array([hx * hy for _, _, hx, hy in spec.boxes])
        masses = spec.mass * areas / areas.sum()
        geoms = [
            f'<geom name="obj{k}_g{i}" type="box" pos="{cx:.4f} {cy:.4f} 0" '
            f'size="{hx:.4f} {hy:.4f} {hz:.4f}" mass="{m:.4f}" {common}/>'
            for i, ((cx, cy, hx, hy), m) in enumerate(zip(spec.boxes, masses))
        ]
    return (
        f'<body name="obj{k}" pos="0 0 {table_z + hz + 0.001:.4f}">'
        f'<freejoint name="obj{k}_free"/>{"".join(geoms)}</body>'
    )


def build_mjcf(
    objects: list[ObjectSpec],
    *,
    table_z: float,
    table_centre: tuple[float, float],
    camera_pos: tuple[float, float, float],
    camera_xyaxes: tuple[float, ...],
    fovy_deg: float,
    image_size: tuple[int, int],
    finger_radius: float,
    park_pos: tuple[float, float, float],
    timestep: float,
    arm: tuple[str, str, str] | None = None,
) -> str:
    """The whole cell: lit table, the overhead camera, the objects and the robot: the mocap
    finger, or `arm` = (defaults, body, actuators) MJCF fragments (the Sawyer, `sawyer_kinematics`)
    whose finger geom is also named "finger"."""
    w, h = image_size
    cx, cy = table_centre
    bodies = "".join(_object_xml(k, s, table_z) for k, s in enumerate(objects))
    px, py, pz = park_pos
    if arm is None:
        robot, defaults, actuators = f"""<body name="pusher" mocap="true" pos="{px} {py} {pz}">
      <geom name="finger" type="cylinder" pos="0 0 0.04" size="{finger_radius} 0.04"
            rgba="0.2 0.2 0.22 1" friction="0.3 0.005 0.0001" contype="2" conaffinity="2"/>
    </body>""", "", ""
    else:
        defaults, robot, actuators = arm  # joint ranges in radians
        defaults = f'<compiler angle="radian"/><default>{defaults}</default>'
        actuators = f"<actuator>{actuators}</actuator>"
    return f"""<mujoco model="ocmpc_push_cell">
  <option timestep="{timestep}" integrator="implicitfast"/>
  {defaults}
  <visual><global offwidth="{w}" offheight="{h}"/><quality shadowsize="0"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0 0 0"/></visual>
  <worldbody>
    <light directional="true" pos="{cx} {cy} 2" dir="0 0 -1" diffuse="0.35 0.35 0.35"
           castshadow="false"/>
    <geom name="table" type="box" pos="{cx} {cy} {table_z - 0.02}" size="0.5 0.5 0.02"
          rgba="0.62 0.60 0.57 1" friction="0.3 0.005 0.0001" contype="1" conaffinity="1"/>
    <camera name="overhead" pos="{camera_pos[0]} {camera_pos[1]} {camera_pos[2]}"
            xyaxes="{' '.join(str(v) for v in camera_xyaxes)}" fovy="{fovy_deg}"/>
    {robot}
    {bodies}
  </worldbody>
  {actuators}
</mujoco>
"""
