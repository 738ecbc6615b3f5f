"""Train every model family a few steps at tiny widths on real collected shards: run by
test_portable_numerics.py in a subprocess (with and without `ONEDNN_MAX_CPU_ISA=AVX2`) under a
timeout, because a oneDNN defect on some CPUs hangs or kills the process instead of failing.

Widths are below 8 and 16 input channels on purpose: those are the ones oneDNN's strided 1x1
backward mishandled (issue 24). Prints one line per family: `<family> ok <loss> <seconds>`.

    python tests/train_every_family.py TRAIN_FOLDER VAL_FOLDER WORK_DIR
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import torch


def main(train_folder: str, val_folder: str, work: str) -> int:
    from ocmpc_core.transition_data import TransitionData
    from ocmpc_models.correction_model import CorrectionConfig
    from ocmpc_models.flow_model import FlowModelConfig
    from ocmpc_models.forward_model import ForwardModelConfig
    from ocmpc_models.implicit_model import ImplicitModelConfig
    from ocmpc_models.unet_segmenter import UNetConfig
    from ocmpc_training import train_correction, train_forward, train_segmentation

    torch.set_num_threads(2)  # the defect needs more than one thread
    from ocmpc_models.crop_encoder import CropEncoder

    # the shared encoder fed channels-last frames (a camera image moved to NCHW without a copy):
    # hung on every try before the fix on an AVX2 CPU
    t0 = time.perf_counter()
    encoder = CropEncoder(3, 4, 8)
    frames = torch.rand(16, 64, 64, 3).movedim(-1, 1)
    for _ in range(3):
        loss = encoder(frames).square().mean()
        loss.backward()
    _report("crop_encoder", float(loss), t0)
    train_data, val_data = TransitionData.load(train_folder), TransitionData.load(val_folder)
    forward = ForwardModelConfig(image_size=64, crop_size=16, encoder_width=4, feature_dim=8,
                                 hidden=16, action_dim=8, decoder_size=32, decoder_patch=8,
                                 decoder_width=8)
    families = {
        "forward": forward,
        "forward_no_in": ForwardModelConfig(**{**forward.__dict__, "rounds": 0}),
        "implicit": ImplicitModelConfig(image_size=64, input_size=32, encoder_width=4,
                                        feature_dim=8, hidden=16, decoder_width=8),
        "flow": FlowModelConfig(image_size=64, input_size=32, kernels=2, kernel_size=5, width=4),
    }
    root = Path(work)
    for name, config in families.items():
        t0 = time.perf_counter()
        _, history = train_forward.train(
            config, train_data, val_data, steps=4, batch=16, lr=1e-3, device="cpu", seed=0,
            resume=False, val_every=4, progress=False, work=root / name)
        _report(name, history[-1]["total"], t0)

    t0 = time.perf_counter()
    _, history = train_correction.train(
        CorrectionConfig(image_size=64, crop_size=16, width=4, max_jitter_px=4.0),
        train_data, val_data, steps=4, batch=16, lr=1e-3, seed=0, val_every=4, progress=False)
    _report("correction", history[-1]["error_after_px"], t0)

    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    rgbs = rng.integers(0, 256, (8, 64, 64, 3), dtype=np.uint8)
    masks = rng.random((8, 64, 64)) > 0.7
    model = train_segmentation.train(rgbs, masks, UNetConfig(width=4), steps=4, batch=4,
                                     lr=1e-3, seed=0, progress=False)
    _report("segmenter", train_segmentation.iou(model, rgbs, masks), t0)
    return 0


def _report(family: str, value: float, t0: float) -> None:
    if not math.isfinite(value):
        raise SystemExit(f"{family}: non-finite result {value}")
    print(f"{family} ok {value:.4g} {time.perf_counter() - t0:.1f}", flush=True)


if __name__ == "__main__":
    raise SystemExit(main(*sys.argv[1:4]))
