"""The one dataset schema of the project: random-push videos in HDF5 shards, and their reader.

A collection folder holds `meta.json` (what was asked for) and shards `shard-00000.h5`, each a
fixed range of video indices, written to `*.h5.partial` and renamed when complete: a killed run
leaves at most partial files, which a resumed run deletes and redoes, so no record is ever broken
or duplicated.

Per shard (V videos, T pushes each, N = most objects per video; absent objects are NaN):

| dataset | shape | dtype | meaning |
|---|---|---|---|
| `images` | V, T+1, H, W, 3 | uint8 | RGB before push 1 ... after push T |
| `depth` (optional) | V, T+1, H, W | float16 | metres along the optical axis |
| `actions_m` | V, T, 2, 2 | float32 | [start, end] xy in `base` metres |
| `actions_px` | V, T, 2, 2 | float32 | [start, end] pixels (table-plane projection) |
| `executed` | V, T | bool | False if the executor refused to lower the finger |
| `centres_m` | V, T+1, N, 2 | float32 | object centres xy in `base` |
| `centres_px` | V, T+1, N, 2 | float32 | object centres in pixels (the paper's b) |
| `yaw` | V, T+1, N | float32 | object yaw (radians) |
| `ids` | V, N | int32 | object identity (correspondence across time); -1 = no object |
| `n_objects`, `video_index`, `seed` | V | int | objects in the video, global index, scene seed |
| `objects_json` | V | str | object composition (shape, boxes, colour, mass, friction) |

Shard attributes: `schema_version`, `camera_K` (3x3), `T_base_camera` (4x4), `image_width`,
`image_height`, `table_z`, `envelope` (JSON), `protocol`. Reading needs h5py only (no rclpy, no
torch).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SCHEMA_VERSION = 1
SHARD_PATTERN = "shard-{:05d}.h5"
_SHARD_RE = re.compile(r"^shard-(\d{5})\.h5$")


class DatasetError(ValueError):
    """A dataset folder or file that does not follow the schema; the message names the file."""


def shard_path(folder: Path | str, shard: int) -> Path:
    return Path(folder) / SHARD_PATTERN.format(shard)


def complete_shards(folder: Path | str) -> dict[int, Path]:
    """Completed shards by index (partial files are not listed)."""
    folder = Path(folder)
    out = {}
    for p in folder.glob("shard-*.h5"):
        m = _SHARD_RE.match(p.name)
        if m:
            out[int(m.group(1))] = p
    return dict(sorted(out.items()))


def write_shard(path: Path, videos: list[dict], attrs: dict, with_depth: bool) -> None:
    """Write `videos` (dicts of per-video arrays, see the table) atomically to `path`."""
    import h5py

    n_max = max(v["centres_m"].shape[1] for v in videos)

    def padded(key: str) -> np.ndarray:  # pad the object axis (axis 1 of a video's array) with NaN
        return np.stack(
            [
                np.pad(
                    v[key],
                    [(0, 0), (0, n_max - v[key].shape[1])] + [(0, 0)] * (v[key].ndim - 2),
                    constant_values=np.nan,
                )
                for v in videos
            ]
        )

    tmp = path.with_suffix(".h5.partial")
    with h5py.File(tmp, "w") as f:
        imgs = np.stack([v["images"] for v in videos])
        f.create_dataset("images", data=imgs, chunks=(1, 1, *imgs.shape[2:]), compression="lzf")
        if with_depth:
            d = np.stack([v["depth"] for v in videos]).astype(np.float16)
            f.create_dataset("depth", data=d, chunks=(1, 1, *d.shape[2:]), compression="lzf")
        for key in ("actions_m", "actions_px"):
            f.create_dataset(key, data=np.stack([v[key] for v in videos]).astype(np.float32))
        f.create_dataset("executed", data=np.stack([v["executed"] for v in videos]).astype(bool))
        for key in ("centres_m", "centres_px", "yaw"):
            f.create_dataset(key, data=padded(key).astype(np.float32))
        f.create_dataset(
            "ids",
            data=np.stack(
                [np.pad(v["ids"], (0, n_max - len(v["ids"])), constant_values=-1) for v in videos]
            ).astype(np.int32),
        )
        for key in ("n_objects", "video_index", "seed"):
            f.create_dataset(key, data=np.array([v[key] for v in videos], dtype=np.int64))
        f.create_dataset(
            "objects_json",
            data=np.array([v["objects_json"] for v in videos], dtype=object),
            dtype=h5py.string_dtype(),
        )
        f.attrs["schema_version"] = SCHEMA_VERSION
        for key, value in attrs.items():
            f.attrs[key] = value
    tmp.replace(path)


@dataclass(frozen=True)
class ShardInfo:
    path: Path
    videos: int
    steps: int
    max_objects: int
    image_size: tuple[int, int]


def open_shard(path: Path | str):
    """Open a shard read-only after checking its schema; raises DatasetError naming the file."""
    import h5py

    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise DatasetError(f"{path}: not a readable HDF5 file ({exc})") from exc
    version = f.attrs.get("schema_version")
    if version != SCHEMA_VERSION:
        f.close()
        raise DatasetError(f"{path}: schema_version {version}, this code reads {SCHEMA_VERSION}")
    missing = [
        k
        for k in (
            "images",
            "actions_m",
            "actions_px",
            "centres_px",
            "centres_m",
            "ids",
            "n_objects",
        )
        if k not in f
    ]
    if missing:
        f.close()
        raise DatasetError(f"{path}: missing datasets {missing}")
    return f


def shard_info(path: Path | str) -> ShardInfo:
    with open_shard(path) as f:
        v, t1, h, w, _ = f["images"].shape
        return ShardInfo(Path(path), v, t1 - 1, f["centres_px"].shape[2], (w, h))


def camera_of(shard) -> tuple[np.ndarray, np.ndarray, int, int]:
    """(K, T_base_camera, width, height) recorded in an open shard."""
    a = shard.attrs
    return (
        np.asarray(a["camera_K"]),
        np.asarray(a["T_base_camera"]),
        int(a["image_width"]),
        int(a["image_height"]),
    )


# ---- the public Pushing-Dataset layout (real Sawyer recordings) --------------------------------
@dataclass(frozen=True)
class PushRecord:
    """One real push: image before, image after, and the push in pixels of those images."""

    start_image: Path
    end_image: Path
    start_px: np.ndarray
    end_px: np.ndarray
    line: int = 0  # in data.txt, for errors about this push


def read_pushing_dataset(folder: Path | str) -> list[PushRecord]:
    """Parse `data.txt` of the Pushing-Dataset layout: one push per line, `start_img end_img sx sy
    ex ey`.

    Image paths are relative to the folder. Blank lines and `#` comments are skipped; anything else
    malformed raises DatasetError with the line number.
    """
    folder = Path(folder)
    index = folder / "data.txt"
    if not index.is_file():
        raise DatasetError(
            f"{index}: not found (expected one push per line: start_img end_img sx sy ex ey)"
        )
    records = []
    for n, line in enumerate(index.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        fields = line.split()
        if len(fields) != 6:
            raise DatasetError(
                f"{index}:{n}: expected 6 fields 'start_img end_img sx sy ex ey', got "
                f"{len(fields)}"
            )
        try:
            sx, sy, ex, ey = (float(v) for v in fields[2:])
        except ValueError as exc:
            raise DatasetError(
                f"{index}:{n}: push coordinates are not numbers: {fields[2:]}"
            ) from exc
        if not np.all(np.isfinite([sx, sy, ex, ey])):
            raise DatasetError(f"{index}:{n}: push coordinates are not finite")
        start, end = folder / fields[0], folder / fields[1]
        for p in (start, end):
            if not p.is_file():
                raise DatasetError(f"{index}:{n}: image {p} does not exist")
        records.append(PushRecord(start, end, np.array([sx, sy]), np.array([ex, ey]), n))
    if not records:
        raise DatasetError(f"{index}: no pushes listed")
    return records


def write_meta(folder: Path, meta: dict) -> None:
    """Record what a collection was asked for; a resumed run must ask for the same."""
    path = folder / "meta.json"
    if path.exists():
        old = json.loads(path.read_text())
        if old != meta:
            diff = {
                k: (old.get(k), meta.get(k))
                for k in set(old) | set(meta)
                if old.get(k) != meta.get(k)
            }
            raise DatasetError(
                f"{path}: this folder was collected with other settings {diff}; "
                "use another --out or the same settings to resume"
            )
        return
    tmp = path.with_suffix(".json.partial")
    tmp.write_text(json.dumps(meta, indent=2, sort_keys=True))
    tmp.replace(path)
