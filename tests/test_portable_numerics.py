"""Every model family trains on any x86-64 CPU: oneDNN's strided 1x1 backward hangs (AVX2) or
crashes (AVX-512) on channels-last inputs with few channels (issue 24), so the networks never
reach it. Shipped weights give the same outputs as before the change."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from ocmpc_core.image_tensor import rgb_to_tensor
from ocmpc_models.crop_encoder import SubsampledPointwiseConv

SCRIPT = Path(__file__).with_name("train_every_family.py")
FAMILIES = ("crop_encoder", "forward", "forward_no_in", "implicit", "flow", "correction",
            "segmenter")


def test_images_reach_the_networks_in_nchw_memory():
    x = rgb_to_tensor(torch.zeros(2, 5, 7, 3, dtype=torch.uint8))
    assert x.shape == (2, 3, 5, 7) and x.is_contiguous()


@pytest.mark.parametrize("shape", [(5, 7, 3), (4, 5, 7, 3), (3, 2, 6, 5, 3)])
def test_images_convert_to_the_same_floats_as_the_plain_formula(shape):
    """The one-pass conversion equals `movedim -> contiguous -> float / 255` bit for bit, for
    numpy and torch inputs, with and without a batch axis."""
    rgb = np.random.default_rng(0).integers(0, 256, shape, dtype=np.uint8)
    ref = torch.from_numpy(rgb).movedim(-1, -3).contiguous().float() / 255.0
    ref = ref[None] if rgb.ndim == 3 else ref
    for given in (rgb, torch.from_numpy(rgb)):
        out = rgb_to_tensor(given)
        assert out.dtype == torch.float32 and out.is_contiguous()
        assert torch.equal(out, ref)


@pytest.mark.parametrize("layout", [torch.contiguous_format, torch.channels_last])
def test_the_subsampled_shortcut_is_the_strided_conv(layout):
    torch.manual_seed(0)
    ours = SubsampledPointwiseConv(4, 8, 2)
    ref = nn.Conv2d(4, 8, 1, 2, bias=False)
    ref.load_state_dict(ours.state_dict())  # same parameters, same names
    x = torch.randn(3, 4, 9, 10).to(memory_format=layout)
    torch.testing.assert_close(ours(x), ref(x), rtol=0, atol=1e-6)


def _beyond_avx2() -> bool:
    """Whether this CPU has an ISA oneDNN prefers to AVX2 (AVX-512, AVX-VNNI, AMX); where it has
    none, the machine's own ISA *is* AVX2 and one run covers both cases."""
    try:
        flags = next(line for line in open("/proc/cpuinfo") if line.startswith("flags")).split()
    except (OSError, StopIteration):
        return True  # unknown: run both
    return any(f.startswith(("avx512", "avx_vnni", "amx")) for f in flags)


ISAS = [pytest.param("AVX2", id="avx2"), pytest.param(None, id="native")] if _beyond_avx2() \
    else [pytest.param("AVX2", id="avx2-is-native")]


@pytest.mark.parametrize("isa", ISAS)
def test_every_family_trains_at_tiny_widths(tiny_folder, tmp_path, isa):
    env = dict(os.environ)
    env.pop("ONEDNN_MAX_CPU_ISA", None)
    if isa:
        env["ONEDNN_MAX_CPU_ISA"] = isa
    run = subprocess.run(
        [sys.executable, str(SCRIPT), str(tiny_folder / "train"), str(tiny_folder / "val"),
         str(tmp_path)],
        env=env, capture_output=True, text=True, timeout=150,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    trained = {line.split()[0] for line in run.stdout.splitlines() if " ok " in line}
    assert trained == set(FAMILIES), run.stdout
