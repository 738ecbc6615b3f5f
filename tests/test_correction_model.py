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


def test_the_trackers_inference_copy_corrects_as_the_model_as_trained():
    """The tracker corrects with `for_inference`'s copy (BatchNorms folded, few crops without
    oneDNN): the same centres to 1e-4 px on the shipped model; the model handed in keeps its
    BatchNorms and its training mode; folding a folded copy returns it."""
    from ocmpc_perception.tracker import ObjectTracker

    model = CorrectionModel.load("models/correction").train()
    tracker = ObjectTracker(model)
    assert model.training and not tracker.correction.training
    g = torch.Generator().manual_seed(0)
    first, now = torch.rand(2, 1, 3, 128, 128, generator=g)
    b = torch.rand(1, 3, 2, generator=g) * 80 + 24
    with torch.no_grad():
        got = tracker.correction.correct(tracker.correction.templates(first, b), now, b + 2)
        want = model.eval().correct(model.templates(first, b), now, b + 2)
    torch.testing.assert_close(got, want, rtol=0, atol=1e-4)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in tracker.correction.modules())
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules())
    assert tracker.correction.for_inference() is tracker.correction
    assert ObjectTracker(tracker.correction).correction is tracker.correction
