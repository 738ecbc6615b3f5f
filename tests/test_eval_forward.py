"""eval_forward's window splits on a hand-made track: which windows collided, which objects were
shoved (moved by another object, not by the finger)."""

from types import SimpleNamespace

import numpy as np

from ocmpc_evaluation.eval_forward import collided_windows, shoved_objects


def test_a_shoved_object_is_the_one_that_moved_less_at_a_push_that_moved_two():
    # one video, 2 objects, 3 pushes: the finger moves object 0 by 1 cm; then object 0 by 1 cm
    # and object 1 (shoved) by 5 mm; then object 1 alone by 1 mm (below 2 mm: did not move)
    steps = np.array([[[0.01, 0.0], [0.0, 0.0]],
                      [[0.01, 0.0], [0.005, 0.0]],
                      [[0.0, 0.0], [0.001, 0.0]]])
    centres = np.concatenate([np.zeros((1, 2, 2)), np.cumsum(steps, 0)])[None]  # (1, 4, 2, 2)
    data = SimpleNamespace(centres_m=centres)
    starts, videos = np.array([0, 1, 2, 0]), np.zeros(4, dtype=int)
    assert collided_windows(data, starts[:3], videos[:3], 1).tolist() == [False, True, False]
    assert shoved_objects(data, starts[:3], videos[:3], 1).tolist() == [
        [False, False], [False, True], [False, False]]
    # a window is as shoved as any of its pushes: three pushes from the first
    assert shoved_objects(data, starts[3:], videos[3:], 3).tolist() == [[False, True]]
    # a NaN (object unseen) moves nothing
    centres[0, 2, 1] = np.nan
    assert not shoved_objects(data, starts[1:2], videos[1:2], 1).any()
