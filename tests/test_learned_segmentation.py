"""The learned segmentation path: sim-annotated images -> U-Net -> masks good enough to find
objects.
"""

import subprocess
import sys

import numpy as np
import pytest

from ocmpc_models.unet_segmenter import UNetConfig, UNetSegmenter
from ocmpc_perception.segmentation import SegmentationConfig, detect_objects
from ocmpc_training.train_segmentation import iou, load_pairs, train

# the annotated set is made once: its tests run on one worker
pytestmark = pytest.mark.xdist_group("annotated")


@pytest.fixture(scope="module")
def annotated(tmp_path_factory):
    out = tmp_path_factory.mktemp("segset")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "ocmpc_sim_bridge.make_segmentation_set",
            "--out",
            str(out),
            "--images",
            "30",
            "--size",
            "64",
        ],
        check=True,
        capture_output=True,
    )
    return load_pairs(out / "images", out / "masks")


def test_unet_from_30_annotated_images_segments_held_out_scenes(annotated, cell, tmp_path):
    rgbs, masks, names = annotated
    assert len(names) == 30 and masks.any(axis=(1, 2)).all()
    model = train(
        rgbs[:24],
        masks[:24],
        UNetConfig(width=4),
        steps=200,
        batch=8,
        lr=3e-3,
        seed=0,
        progress=False,
    )
    score = iou(model, rgbs[24:], masks[24:])
    print(f"held-out IoU {score:.3f}")
    assert score > 0.7
    model.save(tmp_path / "seg")
    model = UNetSegmenter.load(tmp_path / "seg")
    found = sum(
        len(detect_objects(rgb, SegmentationConfig(method="learned"), learned=model)) == 1 + i % 4
        for i, rgb in zip(range(24, 30), rgbs[24:])
    )
    assert found >= 4, f"object count right on only {found}/6 held-out images"


def test_learned_path_needs_a_model_and_a_fitting_size():
    with pytest.raises(ValueError, match="needs a segmentation model"):
        detect_objects(np.zeros((64, 64, 3), np.uint8), SegmentationConfig(method="learned"))
    with pytest.raises(ValueError, match="divisible by 8"):
        UNetSegmenter(UNetConfig(width=4)).mask(np.zeros((60, 64, 3), np.uint8))
