"""`ros2 run ocmpc_recording import_pushing_dataset --src FOLDER --out SHARDS --camera-info FILE`:
the paper's public Pushing-Dataset layout (`data.txt`: `start_img end_img sx sy ex ey`, pixels)
into training shards of the project's schema.

Every image goes through the models' view of its camera (`ModelView`: the table ROI cut out and
resized), object centres come from segmentation (the same `detect_objects` the node runs, ids kept
across a video by appearance, then by continuity as the recorder keeps them), pushes are lifted
from pixels to the table plane. Consecutive pushes whose images chain (one's end image is the next
one's start image) become one video. The camera is a YAML or JSON file: the ROS camera_calibration
fields (`image_width`, `image_height`, `camera_matrix: {data: [9]}`) or `width`/`height`/`K`, plus
`T_base_camera` (4x4, the optical frame in `base`); images of another size but the same aspect (a
resized dataset) are allowed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.model_view import ModelView, ModelViewError
from ocmpc_core.push_dataset import (
    DatasetError,
    PushRecord,
    read_pushing_dataset,
    shard_path,
    write_meta,
    write_shard,
)
from ocmpc_perception.segmentation import AppearanceRegistry, SegmentationConfig, detect_objects

from .video_recorder import continuity_order

VIDEOS_PER_SHARD = 25


def read_camera_file(path: Path | str) -> CameraModel:
    """A camera model from a YAML/JSON camera file (see the module docstring)."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise DatasetError(f"{path}: cannot read the camera file ({exc})") from exc
    if not isinstance(data, dict):
        raise DatasetError(f"{path}: expected a mapping of camera fields")
    try:
        width = int(data.get("image_width", data.get("width")))
        height = int(data.get("image_height", data.get("height")))
        K = data.get("camera_matrix", {}).get("data") if "camera_matrix" in data else data["K"]
        K = np.asarray(K, dtype=np.float64).reshape(3, 3)
        T = np.asarray(data["T_base_camera"], dtype=np.float64).reshape(4, 4)
        return CameraModel(K, width, height, T)
    except (KeyError, TypeError, ValueError) as exc:
        raise DatasetError(
            f"{path}: needs image_width/width, image_height/height, camera_matrix.data/K (9 "
            f"numbers) and T_base_camera (16 numbers): {exc}") from exc


def chain(records: list[PushRecord]) -> list[list[PushRecord]]:
    """Runs of consecutive pushes whose images chain: one video each."""
    videos: list[list[PushRecord]] = []
    for r in records:
        if videos and videos[-1][-1].end_image == r.start_image:
            videos[-1].append(r)
        else:
            videos.append([r])
    return videos


class _Importer:
    def __init__(self, camera: CameraModel, config: SegmentationConfig, table_z: float) -> None:
        self.camera, self.config, self.table_z = camera, config, table_z
        self.views: dict[tuple[int, int], ModelView] = {}

    def view(self, width: int, height: int, where: str) -> ModelView:
        if (width, height) not in self.views:
            try:
                self.views[width, height] = ModelView.for_image(self.camera, width, height)
            except ModelViewError as exc:
                raise DatasetError(f"{where}: {exc}") from exc
        return self.views[width, height]

    def image(self, path: Path, where: str) -> tuple[np.ndarray, ModelView]:
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise DatasetError(f"{where}: image {path} cannot be read (not an image?)")
        return bgr[:, :, ::-1].copy(), self.view(bgr.shape[1], bgr.shape[0], where)

    def video(self, pushes: list[PushRecord], src: Path, index: int) -> dict:
        registry = AppearanceRegistry()
        images, centres_m, centres_px, actions_px, actions_m = [], [], [], [], []
        paths = [pushes[0].start_image] + [r.end_image for r in pushes]
        lines = [pushes[0].line] + [r.line for r in pushes]
        for path, line in zip(paths, lines):
            where = f"{src / 'data.txt'}:{line}"
            rgb, view = self.image(path, where)
            view_rgb = view.image(rgb)
            dets = registry.assign(detect_objects(view_rgb, self.config, camera=view.view_camera,
                                                  table_z=self.table_z))
            px = np.array([d.pixel if d else (np.nan, np.nan) for d in dets]).reshape(-1, 2)
            xy = np.array([d.point[:2] if d else (np.nan, np.nan) for d in dets]).reshape(-1, 2)
            if centres_px and len(centres_px[-1]) == len(px):  # ids by continuity, as recorded
                order = continuity_order(np.array(centres_px[-1]), px)
                px, xy = px[order], xy[order]
            images.append(view_rgb)
            centres_px.append(px.tolist())
            centres_m.append(xy.tolist())
        for r in pushes:
            _, view = self.image(r.start_image, f"{src / 'data.txt'}:{r.line}")
            # dataset pixels are the image's; the view's camera was scaled to that image
            px = view.to_view_px(np.array([r.start_px, r.end_px]))
            actions_px.append(px)
            actions_m.append(view.view_camera.pixel_to_plane(px, self.table_z)[:, :2])
        n = max(len(c) for c in centres_px)
        if n == 0:
            raise DatasetError(f"{src / 'data.txt'}:{pushes[0].line}: no object found in the "
                               f"video's images by segmentation method '{self.config.method}'")

        def pad(rows):
            return np.array([list(r) + [(np.nan, np.nan)] * (n - len(r)) for r in rows], float)

        return {
            "images": np.stack(images),
            "actions_m": np.array(actions_m),
            "actions_px": np.array(actions_px),
            "executed": np.ones(len(pushes), bool),
            "centres_m": pad(centres_m),
            "centres_px": pad(centres_px),
            "yaw": np.full((len(images), n), np.nan),
            "ids": np.arange(n),
            "n_objects": n,
            "video_index": index,
            "seed": -1,
            "objects_json": json.dumps({"images": [str(p.relative_to(src)) for p in paths]}),
        }


def import_folder(src: Path, out: Path, camera: CameraModel, config: SegmentationConfig,
                  table_z: float = 0.0, progress: bool = True) -> tuple[int, int]:
    """(videos, pushes) written to `out` from the Pushing-Dataset folder `src`."""
    records = read_pushing_dataset(src)  # DatasetError with the line number
    videos = chain(records)
    importer = _Importer(camera, config, table_z)
    out.mkdir(parents=True, exist_ok=True)
    write_meta(out, {"source": str(src.resolve()), "protocol": "pushing_dataset",
                     "segmentation": config.method, "schema_version": 1})
    for partial in out.glob("*.partial"):
        partial.unlink()
    view_camera = importer.view(camera.width, camera.height, str(src)).view_camera
    attrs = {"camera_K": view_camera.K, "T_base_camera": view_camera.T_base_camera,
             "image_width": view_camera.width, "image_height": view_camera.height,
             "table_z": table_z, "envelope": json.dumps({}), "protocol": "pushing_dataset",
             "source_camera_K": camera.K, "source_width": camera.width,
             "source_height": camera.height}
    items = range(0, len(videos), VIDEOS_PER_SHARD)
    if progress:
        from tqdm import tqdm

        items = tqdm(items, desc="import", unit="shard", file=sys.stderr)
    for shard, first in enumerate(items):
        batch = [importer.video(v, src, first + k)
                 for k, v in enumerate(videos[first:first + VIDEOS_PER_SHARD])]
        write_shard(shard_path(out, shard), batch, attrs, with_depth=False)
    return len(videos), len(records)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", required=True, help="Pushing-Dataset folder (data.txt + images)")
    ap.add_argument("--out", required=True, help="shard folder to write")
    ap.add_argument("--camera-info", required=True,
                    help="camera file (YAML/JSON): intrinsics and T_base_camera")
    ap.add_argument("--saturation-min", type=int, default=SegmentationConfig().saturation_min,
                    help="segmentation: HSV saturation above which a pixel is an object's")
    ap.add_argument("--table-z", type=float, default=0.0, help="table height in base (m)")
    a = ap.parse_args(argv)
    try:
        camera = read_camera_file(a.camera_info)
        config = SegmentationConfig(saturation_min=a.saturation_min)
        videos, pushes = import_folder(Path(a.src), Path(a.out), camera, config, a.table_z)
    except (DatasetError, ValueError) as exc:
        print(f"import_pushing_dataset: {exc}", file=sys.stderr)
        return 2
    print(f"import_pushing_dataset: {a.out}: {videos} videos, {pushes} pushes from {a.src}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
