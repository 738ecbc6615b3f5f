"""Random pushes for data collection in the sim: the paper's synthetic protocol (it reads the
objects' true centres, so it is sim-only; the real cell's appendix-A sampler is
`ocmpc_recording.appendix_a`).

Returns a push (start, end) in `base` metres that passes the envelope check.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ocmpc_core.push_envelope import PushEnvelope

EDGE_M = 0.06  # an object closer than this to the workspace edge is pushed back inwards
TOWARD_OTHER_P = 0.5  # with several objects, this share of pushes heads at another object


def random_push(
    centres_xy: np.ndarray,
    envelope: PushEnvelope,
    rng: np.random.Generator,
    occupied: Callable[[np.ndarray], bool] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Synthetic protocol: pick an object, start 2-8 cm from its centre, stroke roughly through it.

    Objects near the workspace edge are pushed inwards, so random videos keep objects in view. With
    several objects, a share `TOWARD_OTHER_P` of pushes heads (noisily) at another object: with
    uniform headings only ~2 % of moving pushes made two objects move, too few to learn
    interaction. With `occupied` (xy -> bool), starts on an object are redrawn (up to 40 times).
    """
    centres_xy = np.asarray(centres_xy)
    k = int(rng.integers(len(centres_xy)))
    target = centres_xy[k]
    lo = np.array([envelope.x_min, envelope.y_min]) + EDGE_M
    hi = np.array([envelope.x_max, envelope.y_max]) - EDGE_M
    inward = np.clip(target, lo, hi) - target
    others = np.delete(centres_xy, k, axis=0)
    if np.linalg.norm(inward) > 1e-6:
        base = np.arctan2(inward[1], inward[0])
        heading = base + rng.uniform(-np.pi / 3, np.pi / 3)
    elif len(others) and rng.random() < TOWARD_OTHER_P:
        to_other = others[int(rng.integers(len(others)))] - target
        heading = np.arctan2(to_other[1], to_other[0]) + rng.normal(0.0, 0.35)
    else:
        heading = rng.uniform(-np.pi, np.pi)
    for attempt in range(40):
        if attempt >= 20:  # the chosen side is crowded: try any side
            heading = rng.uniform(-np.pi, np.pi)
        direction = np.array([np.cos(heading), np.sin(heading)])
        start = target - rng.uniform(0.02, 0.08) * direction
        if occupied is None or not occupied(start):
            break
    wobble = heading + rng.normal(0.0, 0.2)
    end = start + rng.uniform(0.3, 1.0) * envelope.max_length_m * np.array(
        [np.cos(wobble), np.sin(wobble)]
    )
    return envelope.clip(start, end)
