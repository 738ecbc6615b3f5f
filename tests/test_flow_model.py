"""The Flow / Flow-GT baselines: transformations that keep probability mass, training on collected
data, the weights files (shipped ones included), and the controller's plans."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from ocmpc_core.push_envelope import PushEnvelope
from ocmpc_models.flow_model import FlowModel, FlowModelConfig
from ocmpc_models.forward_model import ForwardModel
from ocmpc_models.weights_file import WeightsError

ROOT = Path(__file__).resolve().parents[1]
TINY = FlowModelConfig(image_size=64, input_size=32, kernels=2, kernel_size=5, width=8)


def test_a_kernel_that_shifts_moves_maps_and_their_mean():
    model = FlowModel(TINY)
    b = torch.tensor([[[20.0, 30.0]]])
    maps = model.gaussian_maps(b, 1.0)
    torch.testing.assert_close(model.expected_px(maps), b, atol=1e-3, rtol=0)
    shift = torch.zeros(1, 2, 5, 5)
    shift[:, :, 2, 0] = 1.0  # out(x) = in(x - 2 px): everything moves 2 input px right
    masks = torch.zeros(1, 3, 32, 32)
    masks[:, 1] = 1.0
    moved = FlowModel.move(maps, shift, masks)
    assert abs(float(moved.sum()) - 1.0) < 1e-3  # no mass lost away from the border
    expected = b + torch.tensor([2 / model.scale, 0.0])
    torch.testing.assert_close(model.expected_px(moved), expected, atol=1e-3, rtol=0)
    masks[:, 1], masks[:, 0] = 0.0, 1.0  # mask 0: nothing moves
    torch.testing.assert_close(FlowModel.move(maps, shift, masks), maps)


@pytest.mark.parametrize("weight_location", [0.0, 0.01])  # Flow, Flow-GT
def test_flow_baselines_train_and_round_trip(tiny_data, tmp_path, weight_location):
    from ocmpc_training.train_forward import train

    train_data, val_data = tiny_data
    config = FlowModelConfig(**{**TINY.__dict__, "weight_location": weight_location})
    model, history = train(config, train_data, val_data, steps=60, batch=16, lr=3e-3,
                           device="cpu", seed=0, val_every=30, progress=False,
                           work=tmp_path / "w", resume=False)
    rows = [h for h in history if h["split"] == "train"]
    assert rows[-1]["pred_image"] < 0.9 * rows[0]["pred_image"]
    if weight_location:  # Flow-GT learns to move the true centres
        assert rows[-1]["location_px"] < rows[0]["location_px"]
    with torch.no_grad():
        w = val_data.sample(np.random.default_rng(0), 3, horizon=4)
        located, maps = model.track(w["images"][:, 0], w["b"][:, 0], w["actions"])
    assert len(located) == 4 and located[0].shape == (3, 2, 2) and maps.shape == (3, 2, 32, 32)
    assert torch.isfinite(torch.stack(located)).all()
    model.save(tmp_path / "flow")
    again = FlowModel.load(tmp_path / "flow")
    assert again.config.weight_location == weight_location
    with pytest.raises(WeightsError, match="expected 'ocmpc_forward_model'"):
        ForwardModel.load(tmp_path / "flow")
    data = (tmp_path / "flow.safetensors").read_bytes()
    (tmp_path / "flow.safetensors").write_bytes(data[: len(data) // 3])
    with pytest.raises(WeightsError, match="not a valid safetensors file"):
        FlowModel.load(tmp_path / "flow")


@pytest.mark.parametrize("name", ["flow", "flow_gt"])
def test_the_shipped_flow_models_load_and_are_refused_when_corrupt(tmp_path, name):
    model = FlowModel.load(ROOT / "models" / name)
    assert model.config.image_size == 128
    assert (model.config.weight_location > 0) == (name == "flow_gt")
    for suffix in (".json", ".safetensors"):
        (tmp_path / f"{name}{suffix}").write_bytes((ROOT / "models" / f"{name}{suffix}")
                                                     .read_bytes())
    (tmp_path / f"{name}.safetensors").write_bytes(b"\x00" * 64)
    with pytest.raises(WeightsError):
        FlowModel.load(tmp_path / name)


def test_the_flow_controller_plans_pushes_in_the_envelope_and_moves_its_pixels(cell):
    from ocmpc_core.model_view import ModelView
    from ocmpc_planner.baselines.flow_mpc import FlowMPC
    from ocmpc_planner.cem import CEMConfig
    from ocmpc_planner.mpc import MPCConfig

    cell.reset(seed=3, n_objects=1)
    view = ModelView.for_camera(cell.camera)
    rgb = view.image(cell.render().rgb)
    centre = np.array([s.pixel for s in cell.object_states()])
    centre = view.to_view_px(centre)
    model = FlowModel(FlowModelConfig(width=8)).eval()
    env = cell.config.envelope
    mpc = FlowMPC(model, view.view_camera, env,
                  MPCConfig(CEMConfig(samples=16, elites=4, iterations=2, horizon=2)))
    mpc.start(rgb, centre, rgb, centre + [10.0, 0.0])
    before = mpc.estimated_xy_m()
    np.testing.assert_allclose(mpc.estimated_distances_m(), [np.linalg.norm(
        mpc.pixels_to_metres(centre + [10.0, 0.0]) - mpc.pixels_to_metres(centre))], rtol=1e-3)
    push, predicted, record = mpc.plan()
    PushEnvelope.check(env, push[0], push[1])  # raises if outside
    assert predicted.shape == (1, 2) and np.isfinite(record.cost)
    mpc.observe(rgb, predicted)
    np.testing.assert_allclose(mpc.pixels_to_metres(predicted), mpc.estimated_xy_m(), atol=1e-6)
    mpc.observe(rgb, None)  # not executed: the designated pixels stay
    assert np.isfinite(mpc.estimated_xy_m()).all() and before.shape == (1, 2)
