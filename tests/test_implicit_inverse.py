"""The Imp-Inv controller (issue 16): the inverse head's push, onto the table, into the envelope,
and never started on an object (the executor would refuse the same push forever)."""

import numpy as np
import torch

from ocmpc_models.implicit_model import ImplicitForwardModel, ImplicitModelConfig
from ocmpc_planner.baselines.implicit_inverse import ImplicitInverse


def test_the_inverse_push_is_moved_off_an_object_and_kept_in_the_envelope(cell):
    cell.reset(3, 1, ("cylinder",), poses=np.array([[0.65, 0.0, 0.0]]))
    rgb = cell.render(depth=False, segmentation=False).rgb
    model = ImplicitForwardModel(ImplicitModelConfig(weight_inverse=1.0, encoder_width=4,
                                                     feature_dim=16, hidden=32))
    asked = np.array([[0.65, 0.0], [0.72, 0.0]])  # starts on the cylinder's centre, 7 cm long
    px = cell.camera.project(np.column_stack([asked, np.zeros(2)]))
    model.infer_push = lambda g, goal: torch.tensor(px, dtype=torch.float32)[None]
    controller = ImplicitInverse(model, cell.camera, cell.config.envelope)
    controller.start(rgb, None, rgb, None)
    push, predicted, record = controller.plan()
    assert predicted is None and record is None
    cell.config.envelope.check(*push)  # inside: clipped to the longest push
    assert not cell.occupied(push[0]), push  # moved back along the push, off the object
    direction = (push[1] - push[0]) / np.linalg.norm(push[1] - push[0])
    assert direction[0] > 0.99  # still the push the inverse model asked for
    assert cell.push(*push).executed
