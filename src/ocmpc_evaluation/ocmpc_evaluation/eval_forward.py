"""`ros2 run ocmpc_evaluation eval_forward`: how well forward models predict object locations.

From every window of held-out videos: the true state at t (locations and the image), then k
pushes unrolled without looking at any later image; the error of the predicted centre at steps
1, 5 and 10, in pixels and in cm on the table (through the recorded camera). Models: the learned
model (IN), the "w/o IN" ablation, the paper's analytic baseline, and "no motion" for scale.
Windows are split into "collided" (at some step of the window two or more objects moved > 2 mm,
i.e. the push was passed on) and "not collided"; "shoved" scores, in those windows, only the
objects moved by another object. Writes a JSON table and a figure of unrolled predictions next
to the truth.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import numpy as np
import torch

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.push_dataset import DatasetError
from ocmpc_core.transition_data import TransitionData
from ocmpc_models.analytic_model import AnalyticModel
from ocmpc_models.flow_model import FlowModel
from ocmpc_models.forward_model import ForwardModel
from ocmpc_models.weights_file import WeightsError

HORIZONS = (1, 5, 10)
MOVED_M = 0.002
SHOVED = ("shoved: in those windows, only the objects that moved more than 2 mm at a push that "
          "moved another object more (pushed on by it, not by the finger)")
OBJECT_TOP_Z = 0.035  # centres are top-face projections: convert px -> metres on this plane


def _step_moves_m(data: TransitionData) -> np.ndarray:
    """(V, T, N): how far each push moved each object (metres; 0 where it was not seen)."""
    return np.nan_to_num(np.linalg.norm(np.diff(data.centres_m, axis=1), axis=-1))


def _in_window(per_step: np.ndarray, starts: np.ndarray, videos: np.ndarray,
               horizon: int) -> np.ndarray:
    """Whether `per_step` (V, T, ...) holds at any step of [t, t + horizon) of each window."""
    t = starts[:, None] + np.arange(horizon)[None]
    return per_step[videos[:, None], t].any(1)


def collided_windows(
    data: TransitionData, starts: np.ndarray, videos: np.ndarray, horizon: int
) -> np.ndarray:
    """Whether, within [t, t + horizon), a step moved two or more objects by more than MOVED_M."""
    multi = (_step_moves_m(data) > MOVED_M).sum(-1) >= 2  # (V, T)
    return _in_window(multi, starts, videos, horizon)


def shoved_objects(
    data: TransitionData, starts: np.ndarray, videos: np.ndarray, horizon: int
) -> np.ndarray:
    """(W, N): which objects, within [t, t + horizon), moved more than MOVED_M at a step in
    which another object moved more: pushed on by another object rather than by the finger
    (the shoved ones, whose motion only a model of interaction can predict)."""
    d = _step_moves_m(data)
    return _in_window((d > MOVED_M) & (d < d.max(-1, keepdims=True)), starts, videos, horizon)


@torch.no_grad()
def unroll_errors(data: TransitionData, predictors: dict, horizon: int, batch: int = 256) -> dict:
    """Per predictor: (W, horizon, N) pixel errors over all windows; plus the windows
    themselves.
    """
    videos, starts = np.meshgrid(
        np.arange(data.videos), np.arange(data.steps - horizon + 1), indexing="ij"
    )
    videos, starts = videos.ravel(), starts.ravel()
    # recorded data: segmentation may miss an object in a frame; such windows have no truth
    frames = starts[:, None] + np.arange(horizon + 1)[None]
    seen = np.isfinite(data.centres_px[videos[:, None], frames]).all(-1)  # (W, H+1, N)
    complete = (seen | ~data.mask[videos][:, None, :]).all((1, 2))
    videos, starts = videos[complete], starts[complete]
    errors = {name: [] for name in predictors}
    predictions = {name: [] for name in predictors}
    for i in range(0, len(videos), batch):
        w = data.windows(videos[i : i + batch], starts[i : i + batch], horizon)
        truth = w["b"][:, 1:]  # (B, H, N, 2)
        for name, predict in predictors.items():
            pred = predict(w)  # (B, H, N, 2)
            errors[name].append(torch.linalg.norm(pred - truth, dim=-1).numpy())
            predictions[name].append(pred.numpy())
    mask = data.mask[videos]
    out = {
        name: np.where(mask[:, None, :], np.concatenate(e), np.nan) for name, e in errors.items()
    }
    return {
        "errors": out,
        "predictions": {k: np.concatenate(v) for k, v in predictions.items()},
        "videos": videos,
        "starts": starts,
    }


def learned_predictor(model: ForwardModel):
    def predict(w: dict) -> torch.Tensor:
        state = model.encode(w["images"][:, 0], w["b"][:, 0], w["mask"])
        return torch.stack([s.b for s in model.predict(state, w["actions"])], 1)

    return predict


def flow_predictor(model: FlowModel):
    """Designated pixels at the first frame's centres, moved through the pushes."""
    def predict(w: dict) -> torch.Tensor:
        located, _ = model.track(w["images"][:, 0], w["b"][:, 0], w["actions"])
        return torch.stack(located, 1)

    return predict


def analytic_predictor(model: AnalyticModel):
    return lambda w: torch.stack(model.predict_b(w["b"][:, 0], w["mask"], w["actions"]), 1)


def no_motion_predictor(w: dict) -> torch.Tensor:
    return w["b"][:, :1].expand(-1, w["actions"].shape[1], -1, -1)


def summarise(data: TransitionData, result: dict, camera: CameraModel) -> list[dict]:
    rows = []
    for h in HORIZONS:
        collided = collided_windows(data, result["starts"], result["videos"], h)
        shoved = shoved_objects(data, result["starts"], result["videos"], h)
        for name, err in result["errors"].items():
            e_px = err[:, h - 1]
            pred = result["predictions"][name][:, h - 1]
            truth = data.centres_px[result["videos"], result["starts"] + h]
            pm = camera.pixel_to_plane(pred.reshape(-1, 2), OBJECT_TOP_Z).reshape(
                *pred.shape[:2], 3
            )
            tm = camera.pixel_to_plane(np.nan_to_num(truth).reshape(-1, 2), OBJECT_TOP_Z).reshape(
                *pred.shape[:2], 3
            )
            e_cm = np.where(
                np.isnan(e_px), np.nan, 100 * np.linalg.norm((pm - tm)[..., :2], axis=-1)
            )
            for split, sel in (
                ("all", np.ones_like(collided)),
                ("collided", collided),
                ("not_collided", ~collided),
            ):
                rows.append(
                    {
                        "model": name,
                        "steps": h,
                        "split": split,
                        "windows": int(sel.sum()),
                        "error_px": float(np.nanmean(e_px[sel])) if sel.any() else None,
                        "error_cm": float(np.nanmean(e_cm[sel])) if sel.any() else None,
                    }
                )
            # the shoved objects alone (object-level selection): where interaction decides
            rows.append({"model": name, "steps": h, "split": "shoved",
                         "windows": int(shoved.any(1).sum()),
                         "error_px": float(np.nanmean(e_px[shoved])) if shoved.any() else None,
                         "error_cm": float(np.nanmean(e_cm[shoved])) if shoved.any() else None})
    return rows


def plot_unrolls(
    data: TransitionData, result: dict, path: Path, horizon: int, examples: int = 3
) -> None:
    """Paper Fig. 9: frames t..t+k with the true centre (green) and each model's prediction."""
    import cv2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    palette = [((220, 30, 30), "red"), ((30, 90, 230), "blue"), ((240, 150, 0), "orange"),
               ((150, 40, 200), "purple"), ((0, 160, 160), "teal"), ((40, 40, 40), "black")]
    names = [n for n in result["predictions"] if n != "no motion"]
    colours = {n: palette[i % len(palette)][0] for i, n in enumerate(names)}
    collided = collided_windows(data, result["starts"], result["videos"], horizon)
    pool = collided if collided.any() else np.ones_like(collided)  # few windows: any will do
    picks = np.flatnonzero(pool)[:: max(1, int(pool.sum()) // examples)][:examples]
    steps = [0, 1, 3, 5, 7, horizon]
    fig, axes = plt.subplots(
        len(picks), len(steps), figsize=(2.2 * len(steps), 2.3 * len(picks)), squeeze=False
    )
    for row, w in enumerate(picks):
        v, t0 = result["videos"][w], result["starts"][w]
        # zoom on the objects of this window: a square around every true centre, 18 px margin
        pts = data.centres_px[v, t0 : t0 + horizon + 1][:, data.mask[v]].reshape(-1, 2)
        lo = np.floor(pts.min(0) - 18).clip(0, data.image_size - 1).astype(int)
        side = int(min(data.image_size - lo.max(), max(np.ceil(pts.max(0) + 18 - lo).max(), 32)))
        zoom = 240 / side
        to_px = lambda p: tuple(int(x) for x in ((np.asarray(p) - lo + 0.5) * zoom))  # noqa: E731
        for col, k in enumerate(steps):
            crop = data.images[v, t0 + k][lo[1] : lo[1] + side, lo[0] : lo[0] + side]
            img = np.ascontiguousarray(
                cv2.resize(crop, (240, 240), interpolation=cv2.INTER_NEAREST)
            )
            for n in np.flatnonzero(data.mask[v]):
                cv2.circle(img, to_px(data.centres_px[v, t0 + k, n]), 7, (0, 200, 0), 2)
                if k:
                    for name, col_rgb in colours.items():
                        if name in result["predictions"]:
                            cv2.drawMarker(
                                img,
                                to_px(result["predictions"][name][w, k - 1, n]),
                                col_rgb,
                                cv2.MARKER_CROSS,
                                12,
                                2,
                            )
                if k < horizon:
                    s, e = data.actions_px[v, t0 + k]
                    cv2.arrowedLine(img, to_px(s), to_px(e), (30, 30, 30), 2, tipLength=0.3)
            axes[row, col].imshow(img)
            axes[row, col].set_axis_off()
            if row == 0:
                axes[row, col].set_title(f"t+{k}" + (" (next push)" if k == 0 else ""), fontsize=8)
    fig.suptitle("truth: green circles;  predictions (+): " + ", ".join(
        f"{n} {palette[i % len(palette)][1]}" for i, n in enumerate(names)), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def markdown_table(rows: list[dict], models: list[str]) -> str:
    head = (
        "| model | split | windows | "
        + " | ".join(f"{h}-step error px / cm" for h in HORIZONS)
        + " |"
    )
    lines = [head, "|" + "---|" * (3 + len(HORIZONS))]
    for split in ("all", "collided", "not_collided", "shoved"):
        for name in models:
            cells = [
                next(
                    r
                    for r in rows
                    if r["model"] == name and r["split"] == split and r["steps"] == h
                )
                for h in HORIZONS
            ]
            lines.append(
                f"| {name} | {split} | {cells[-1]['windows']} | "
                + " | ".join(
                    f"{c['error_px']:.2f} / {c['error_cm']:.2f}"
                    if c["error_px"] is not None
                    else "n/a"
                    for c in cells
                )
                + " |"
            )
    return "\n".join(lines)


def write_card_section(
    card: Path, table: str, a: argparse.Namespace, data: TransitionData, figure: Path
) -> None:
    marker = "## Evaluation (eval_forward)"
    text = card.read_text() if card.exists() else f"# Model card: `{card.stem}`\n"
    text = text.split(marker)[0].rstrip() + "\n\n"
    text += (
        f"{marker}\n\n`ros2 run ocmpc_evaluation eval_forward {shlex.join(sys.argv[1:])}` on "
        f"`{a.data}` "
        f"({data.videos} held-out videos x {data.steps} pushes): mean error of the predicted "
        "centre after "
        "k pushes unrolled from the true state, over all objects; collided = a window in which "
        f"some push moved two or more objects; {SHOVED}.\n\n{table}\n\nFigure: `{figure}`\n"
    )
    card.write_text(text)


def write_doc(path: Path, table: str, a: argparse.Namespace, data: TransitionData, result: dict,
              figure: Path) -> None:
    """A page of its own for one evaluation (a held-out recorded set, say)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        f"# Forward models on `{a.data}`\n\n"
        f"Written by `ros2 run ocmpc_evaluation eval_forward {shlex.join(sys.argv[1:])}`: "
        f"{data.videos} held-out videos x {data.steps} pushes, {len(result['starts'])} windows "
        "with every object seen in every frame; mean error of the predicted centre after k "
        "pushes unrolled from the first frame's centres, against the centres in the data "
        f"(collided: a window in which some push moved two or more objects; {SHOVED}).\n\n"
        f"{table}\n\n![unrolled predictions]({figure.name})\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="held-out collection folder")
    ap.add_argument("--model", required=True, help="learned model weights stem (IN)")
    ap.add_argument("--model-label", default="ocmpc (IN)", help="its name in the table")
    ap.add_argument("--no-in", default=None, help="weights stem of the w/o IN ablation")
    ap.add_argument("--flow", default=None, help="weights stem of the Flow baseline")
    ap.add_argument("--flow-gt", default=None, help="weights stem of the Flow-GT baseline")
    ap.add_argument("--also", action="append", default=[], metavar="LABEL=STEM",
                    help="another object-centric model to compare (a fine-tuned one, say)")
    ap.add_argument("--doc", default=None,
                    help="write the table, the command and the figure to this markdown page")
    ap.add_argument("--json", default="out/eval_forward/eval_forward.json")
    ap.add_argument(
        "--figure", default=None, help="unrolled-prediction figure (default: beside --json)"
    )
    ap.add_argument("--max-videos", type=int, default=None)
    ap.add_argument(
        "--card",
        action="append",
        default=[],
        help="model card(s) to (re)write the evaluation section of",
    )
    ap.add_argument(
        "--contact-radius-px", type=float, default=8.0, help="analytic baseline contact radius"
    )
    a = ap.parse_args(argv)
    try:
        data = TransitionData.load(a.data, max_videos=a.max_videos)
        predictors = {a.model_label: learned_predictor(ForwardModel.load(a.model))}
        if a.no_in:
            predictors["w/o IN"] = learned_predictor(ForwardModel.load(a.no_in))
        for label, stem in (("Flow", a.flow), ("Flow-GT", a.flow_gt)):
            if stem:
                predictors[label] = flow_predictor(FlowModel.load(stem))
        for item in a.also:
            label, sep, stem = item.partition("=")
            if not sep or not label or not stem:
                raise DatasetError(f"--also wants LABEL=STEM, got '{item}'")
            predictors[label] = learned_predictor(ForwardModel.load(stem))
    except (DatasetError, WeightsError) as exc:
        print(f"eval_forward: {exc}", file=sys.stderr)
        return 2
    predictors["analytic"] = analytic_predictor(AnalyticModel(a.contact_radius_px))
    predictors["no motion"] = no_motion_predictor
    horizon = max(HORIZONS)
    if data.steps < horizon:
        print(f"eval_forward: videos have {data.steps} pushes, need >= {horizon}", file=sys.stderr)
        return 2
    camera = CameraModel(data.K, data.image_size, data.image_size, data.T_base_camera)
    result = unroll_errors(data, predictors, horizon)
    rows = summarise(data, result, camera)
    out = Path(a.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"data": a.data, "videos": data.videos, "rows": rows}, indent=2))
    figure = Path(a.figure) if a.figure else out.with_suffix(".png")
    plot_unrolls(data, result, figure, horizon)
    table = markdown_table(rows, list(predictors))
    print(table)
    for card in a.card:
        write_card_section(Path(card), table, a, data, figure)
    if a.doc:
        write_doc(Path(a.doc), table, a, data, result, figure)
    print(f"eval_forward: wrote {out} and {figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
