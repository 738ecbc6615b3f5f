"""`ros2 run ocmpc_evaluation bench_perception`: per-frame latency of segmentation and tracking.

Frames come from the simulated cell (2 objects, random pushes between frames). Prints the median
and 90th-percentile milliseconds per frame of each segmentation method, and of one tracker update
(correction model on every object + association), at the given image sizes.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from ocmpc_sim_bridge.push_cell import CellConfig, PushCell
from ocmpc_sim_bridge.push_sampling import random_push

from .measurement_doc import MeasurementLog, interleaved_medians_ms


def _ms(fn, n: int) -> tuple[float, float]:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(1000 * (time.perf_counter() - t0))
    return float(np.median(times)), float(np.percentile(times, 90))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--sizes",
        type=int,
        nargs="+",
        default=[128, 480],
        help="square image sizes (default 128 480)",
    )
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument(
        "--correction", default="models/correction", help="correction weights stem ('' for none)"
    )
    ap.add_argument("--doc", default=None, help="also write the results into this markdown page")
    a = ap.parse_args(argv)
    log = MeasurementLog(
        "bench_perception", "Perception latency per frame (`make bench-perception`)", argv
    )
    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch

    from ocmpc_models.correction_model import CorrectionConfig, CorrectionModel
    from ocmpc_perception.segmentation import SegmentationConfig, detect_objects
    from ocmpc_perception.tracker import ObjectTracker

    log.print(
        f"perception latency: {os.cpu_count()} cores, torch {torch.__version__} "
        f"({torch.get_num_threads()} threads)"
    )
    for size in a.sizes:
        cell = PushCell(CellConfig(image_width=size, image_height=size))
        states = cell.reset(0, n_objects=2)
        rng = np.random.default_rng(0)
        frames = []
        for _ in range(a.frames):
            cell.push(*random_push(cell.poses()[:, :2], cell.config.envelope, rng, cell.occupied))
            frames.append(cell.render(segmentation=False))
        reference = cell.background_image()
        for method in ("saturation", "depth", "reference"):
            cfg = SegmentationConfig(method=method, min_area_px=int(15 * (size / 128) ** 2))
            it = iter(frames * 2)
            med, p90 = _ms(
                lambda: detect_objects((f := next(it)).rgb, cfg, f.depth, cell.camera, reference),
                a.frames,
            )
            log.print(
                f"  {size}x{size} segmentation ({method:10s}) median {med:6.2f} ms, p90 "
                f"{p90:6.2f} ms"
            )
        if a.correction and os.path.exists(a.correction + ".safetensors"):
            correction = CorrectionModel.load(a.correction)
            if correction.config.image_size != size:
                log.print(
                    f"  {size}x{size} tracking: skipped (correction model is for "
                    f"{correction.config.image_size} px)"
                )
                cell.close()
                continue
        else:
            correction = CorrectionModel(CorrectionConfig(image_size=size)).eval()
        tracker = ObjectTracker(correction)
        tracker.initialise(frames[0].rgb, np.array([s.pixel for s in states]))
        it = iter(frames * 2)
        med, p90 = _ms(lambda: tracker.update(next(it).rgb, None, None), a.frames)
        steps = _correction_ms(correction, frames[0].rgb, frames[1].rgb,
                               np.array([s.pixel for s in states]), a.frames)
        log.print(
            f"  {size}x{size} tracker update (C on 2 objects) median {med:6.2f} ms, p90 "
            f"{p90:6.2f} ms; its correction alone: as trained {steps['trained']:.2f} ms, as the "
            f"tracker runs it (BatchNorms folded, few crops without oneDNN) "
            f"{steps['inference']:.2f} ms x{steps['trained'] / steps['inference']:.2f}"
        )
        cell.close()
    _kinect_frames(log, a.frames, _ms)
    log.write(a.doc)


def _correction_ms(correction, first_rgb, rgb, centres, n: int) -> dict[str, float]:
    """Median ms of one correction (the model's iterations on every object) with the model as
    trained and with the tracker's inference copy, interleaved."""
    import torch

    from ocmpc_core.image_tensor import rgb_to_tensor

    b = torch.from_numpy(centres).float()[None]
    first, image = rgb_to_tensor(first_rgb), rgb_to_tensor(rgb)
    models = {"trained": correction.eval(), "inference": correction.for_inference()}
    with torch.no_grad():
        templates = {k: m.templates(first, b) for k, m in models.items()}
        return interleaved_medians_ms(
            {k: (lambda k=k, m=m: m.correct(templates[k], image, b + 1.5))
             for k, m in models.items()}, n)

def _kinect_frames(log, n: int, ms) -> None:
    """What the segmentation node does per Kinect frame: model view (crop + resize of colour and
    depth), then detection at 128 px with the view's camera."""
    from ocmpc_core.model_view import ModelView
    from ocmpc_perception.segmentation import SegmentationConfig, detect_objects
    from ocmpc_sim_bridge.camera_presets import cell_config

    for preset in ("kinect2_hd", "kinect2_qhd"):
        cell = PushCell(cell_config(preset))
        cell.reset(0, n_objects=2)
        frame = cell.render(segmentation=False)
        view = ModelView.for_camera(cell.camera)
        for method in ("saturation", "depth"):
            cfg = SegmentationConfig(method=method)

            def run() -> None:
                rgb, depth = view.image(frame.rgb), view.depth(frame.depth)
                detect_objects(rgb, cfg, depth, view.view_camera)

            med, p90 = ms(run, n)
            log.print(f"  {cell.camera.width}x{cell.camera.height} ({preset}) model view + "
                      f"segmentation ({method:10s}) median {med:6.2f} ms, p90 {p90:6.2f} ms")
        cell.close()


if __name__ == "__main__":
    main()
