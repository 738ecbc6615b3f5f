"""The correction model C: it re-centres jittered locations on held-out videos; files and masks."""

import torch

from ocmpc_models.correction_model import CorrectionConfig, CorrectionModel
from ocmpc_training.train_correction import jitter_errors, train

TINY = CorrectionConfig(image_size=64, crop_size=16, width=8, max_jitter_px=4.0)


def test_correction_reduces_the_error_of_jittered_centres(tiny_data, tmp_path):
    train_data, val_data = tiny_data
    model, history = train(
        TINY,
        train_data,
        val_data,
        steps=250,
        batch=32,
        lr=3e-3,
        seed=0,
        val_every=250,
        progress=False,
    )
    before, after = jitter_errors(model, val_data)
    print(f"held-out jittered centres: {before:.2f} px -> {after:.2f} px")
    assert after < 0.6 * before
    model.save(tmp_path / "c")
    again = CorrectionModel.load(tmp_path / "c")
    assert jitter_errors(again, val_data) == (before, after)


def test_absent_objects_are_not_moved():
    torch.manual_seed(0)
    model = CorrectionModel(TINY).eval()
    images = torch.rand(1, 3, 64, 64)
    b = torch.tensor([[[20.0, 20.0], [40.0, 40.0]]])
    with torch.no_grad():
        out = model.correct(model.templates(images, b), images, b, torch.tensor([[True, False]]))
    assert torch.equal(out[0, 1], b[0, 1])
