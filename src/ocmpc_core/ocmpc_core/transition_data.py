"""Random-push videos (push_dataset shards) held in memory, sampled as batches of (I^t, a, I^t+1)
windows.

Shared by forward-model training and evaluation (and by the correction model's training): one
loader, one notion of "video", objects padded to the largest count with mask False.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .image_tensor import rgb_to_tensor
from .push_dataset import DatasetError, camera_of, complete_shards, open_shard
from .shard_images import ShardImages

VAL_EVERY_NTH_VIDEO = 20


# above this many bytes of images a collection stays in its shards (`ShardImages`); 3 GiB keeps
# a training process well within 6 GB with the model, batches and the frame cache
IN_MEMORY_LIMIT_BYTES = 3 << 30


def _selection(paths, keep, max_videos: int | None) -> list[tuple[Path, np.ndarray, tuple]]:
    """(shard, the indices of its selected videos, one video's image shape) per shard that has
    any, in order, `max_videos` at most."""
    out, total = [], 0
    for path in paths:
        with open_shard(path) as f:
            idx = f["video_index"][:]
            sel = np.flatnonzero([keep(int(v)) for v in idx])
            if max_videos is not None:
                sel = sel[: max(0, max_videos - total)]
            if len(sel):
                out.append((path, sel, tuple(f["images"].shape[1:])))
                total += len(sel)
        if max_videos is not None and total >= max_videos:
            break
    return out


class NoVideosSelected(DatasetError):
    """A folder whose videos were all left out (by the validation split, say)."""


def is_validation_video(video_index: int) -> bool:
    """The one train/validation split of a collection: every 20th video index is held out."""
    return video_index % VAL_EVERY_NTH_VIDEO == VAL_EVERY_NTH_VIDEO - 1


@dataclass
class TransitionData:
    images: np.ndarray  # (V, T+1, H, W, 3) uint8
    centres_px: np.ndarray  # (V, T+1, N, 2) float32, NaN where absent
    centres_m: np.ndarray  # (V, T+1, N, 2)
    actions_px: np.ndarray  # (V, T, 2, 2)
    mask: np.ndarray  # (V, N) bool
    video_index: np.ndarray  # (V,)
    K: np.ndarray
    T_base_camera: np.ndarray

    @property
    def videos(self) -> int:
        return len(self.images)

    @property
    def steps(self) -> int:
        return self.actions_px.shape[1]

    @property
    def image_size(self) -> int:
        return self.images.shape[2]

    def memory_note(self) -> str:
        """'' in memory; else a note saying the images are read from the shards, and why."""
        if not isinstance(self.images, ShardImages):
            return ""
        size = self.images.nbytes / 2**30
        return (f" (images read from the shards as batches need them: {size:.1f} GiB is over "
                f"the {IN_MEMORY_LIMIT_BYTES / 2**30:.0f} GiB in-memory limit)")

    @classmethod
    def load(
        cls,
        folder: Path | str | list[Path | str],
        keep=lambda video_index: True,
        max_videos: int | None = None,
        progress: bool = False,
        in_memory_limit_bytes: int = IN_MEMORY_LIMIT_BYTES,
    ) -> "TransitionData":
        """Load every complete shard of `folder` (videos whose global index passes `keep`); a list
        of folders is loaded one by one and `concat`enated (`max_videos` applies to each).

        Images beyond `in_memory_limit_bytes` stay in the shards (`ShardImages`: read as batches
        ask, an LRU cache), so memory stays bounded whatever the dataset's size; below it they
        are read into memory as before (the small-data path keeps its speed)."""
        if isinstance(folder, (list, tuple)):
            parts = []
            for f in folder:
                try:
                    parts.append(cls.load(f, keep, max_videos, progress, in_memory_limit_bytes))
                except NoVideosSelected:
                    continue  # e.g. a small folder without validation videos
            if not parts:
                raise NoVideosSelected(f"{', '.join(map(str, folder))}: no videos selected")
            return cls.concat(parts)
        shards = complete_shards(folder)
        if not shards:
            raise DatasetError(
                f"{folder}: no complete shards (run `collect --out {folder}` first)"
            )
        parts: dict[str, list] = {
            k: []
            for k in ("images", "centres_px", "centres_m", "actions_px", "ids", "video_index")
        }
        K = T = None
        selected = _selection(shards.values(), keep, max_videos)
        image_bytes = sum(len(sel) * int(np.prod(shape)) for _, sel, shape in selected)
        stream = image_bytes > in_memory_limit_bytes
        streamed: list[tuple[Path, int]] = []
        items = selected
        if progress:
            from tqdm import tqdm

            items = tqdm(items, desc=f"load {Path(folder).name}", unit="shard")
        total = 0
        for path, sel, shape in items:
            with open_shard(path) as f:
                idx = f["video_index"][:]
                for key in parts:  # whole-dataset reads: h5py fancy indexing is ~10x slower
                    if key == "images" and stream:
                        streamed += [(path, int(i)) for i in sel]
                        continue
                    parts[key].append(f[key][:][sel] if key != "video_index" else idx[sel])
                k, t, _, _ = camera_of(f)
                if K is not None and not (np.allclose(K, k) and np.allclose(T, t)):
                    raise DatasetError(f"{path}: camera differs from the other shards of {folder}")
                K, T = k, t
                total += len(sel)
        if not total:
            raise NoVideosSelected(f"{folder}: no videos selected")
        n_max = max(a.shape[2] for a in parts["centres_px"])

        def pad(a: np.ndarray) -> np.ndarray:
            return np.pad(
                a, [(0, 0), (0, 0), (0, n_max - a.shape[2]), (0, 0)], constant_values=np.nan
            )

        ids = np.concatenate(
            [
                np.pad(a, [(0, 0), (0, n_max - a.shape[1])], constant_values=-1)
                for a in parts["ids"]
            ]
        )
        images = (ShardImages(streamed, shape[1:], shape[0]) if stream
                  else np.concatenate(parts["images"]))
        return cls(
            images=images,
            centres_px=np.concatenate([pad(a) for a in parts["centres_px"]]),
            centres_m=np.concatenate([pad(a) for a in parts["centres_m"]]),
            actions_px=np.concatenate(parts["actions_px"]),
            mask=ids >= 0,
            video_index=np.concatenate(parts["video_index"]),
            K=K,
            T_base_camera=T,
        )

    @classmethod
    def concat(cls, parts: list["TransitionData"]) -> "TransitionData":
        """Several collections as one (sim + recorded, say). Videos are cut into consecutive
        pieces of the shortest video length (a 30-push video into three of 10: every transition
        kept but a remainder), objects padded to the most of any. All must have the same image
        size: the models' view; the camera kept is the first's (the views differ in their
        extrinsics only where the collections' cameras did)."""
        if len(parts) == 1:
            return parts[0]
        if any(isinstance(p.images, ShardImages) for p in parts):
            raise DatasetError("collections larger than the in-memory limit are read from their "
                               "shards and cannot be joined with others: train on one folder")
        sizes = {p.image_size for p in parts}
        if len(sizes) > 1:
            raise DatasetError(f"collections have different image sizes {sorted(sizes)}: import "
                               "them through the models' view")
        t = min(p.steps for p in parts)
        n = max(p.mask.shape[1] for p in parts)

        def cut(a: np.ndarray, frames: int, p: TransitionData) -> np.ndarray:
            k = p.steps // t  # pieces per video; frames is t + 1 (states) or t (actions)
            pieces = [a[:, i * t: i * t + frames] for i in range(k)]
            return np.stack(pieces, 1).reshape(-1, frames, *a.shape[2:])

        def objects(a: np.ndarray, fill) -> np.ndarray:
            pad = [(0, 0)] * a.ndim
            pad[2 if a.ndim > 2 else 1] = (0, n - a.shape[2 if a.ndim > 2 else 1])
            return np.pad(a, pad, constant_values=fill)

        out = {k: [] for k in ("images", "centres_px", "centres_m", "actions_px", "mask",
                               "video_index")}
        for p in parts:
            k = p.steps // t
            out["images"].append(cut(p.images, t + 1, p))
            out["centres_px"].append(objects(cut(p.centres_px, t + 1, p), np.nan))
            out["centres_m"].append(objects(cut(p.centres_m, t + 1, p), np.nan))
            out["actions_px"].append(cut(p.actions_px, t, p))
            out["mask"].append(objects(np.repeat(p.mask, k, 0), False))
            out["video_index"].append(np.repeat(p.video_index, k))
        return cls(**{k: np.concatenate(v) for k, v in out.items()}, K=parts[0].K,
                   T_base_camera=parts[0].T_base_camera)

    def windows(
        self, videos: np.ndarray, starts: np.ndarray, horizon: int, device: str = "cpu"
    ) -> dict:
        """Batch of windows: images (B, horizon+1, 3, H, W) float, b (B, horizon+1, N, 2) px,
        actions (B, horizon, 2, 2) px, mask (B, N).
        """
        t = starts[:, None] + np.arange(horizon + 1)[None]
        v = videos[:, None]
        return {
            "images": rgb_to_tensor(self.images[v, t], device),
            "b": torch.from_numpy(np.nan_to_num(self.centres_px[v, t])).float().to(device),
            "actions": torch.from_numpy(self.actions_px[v, t[:, :-1]]).float().to(device),
            "mask": torch.from_numpy(self.mask[videos]).to(device),
        }

    def seen(self) -> np.ndarray:
        """(V, T+1): every object of the video has a centre in that frame. Recorded data can miss
        one (segmentation did not find it); collected data never does."""
        if getattr(self, "_seen", None) is None:
            self._seen = (np.isfinite(self.centres_px).all(-1) | ~self.mask[:, None, :]).all(-1)
        return self._seen

    def _starts(self, rng: np.random.Generator, batch: int, horizon: int):
        """(videos, starts) of `batch` random windows whose frames all have every object."""
        seen = self.seen()
        if seen.all():  # the draw collected data has always had (same models from the same seed)
            videos = rng.integers(0, self.videos, batch)
            return videos, rng.integers(0, self.steps - horizon + 1, batch)
        t = np.arange(self.steps - horizon + 1)[:, None] + np.arange(horizon + 1)[None]
        ok = np.argwhere(seen[:, t].all(-1))  # (windows, [video, start])
        if not len(ok):
            raise DatasetError(f"no {horizon}-push window has every object seen in every frame")
        pick = ok[rng.integers(0, len(ok), batch)]
        return pick[:, 0], pick[:, 1]

    def sample_pairs(self, rng: np.random.Generator, batch: int, device: str = "cpu") -> dict:
        """First frame of a random video with a random later frame of it (for the correction
        model).
        """
        if self.seen().all():
            v = rng.integers(0, self.videos, batch)
            t = rng.integers(0, self.steps + 1, batch)
        else:  # frames where every object was seen, of videos whose first frame has them all
            ok = np.argwhere(self.seen() & self.seen()[:, :1])
            if not len(ok):
                raise DatasetError("no frame has every object seen")
            pick = ok[rng.integers(0, len(ok), batch)]
            v, t = pick[:, 0], pick[:, 1]
        return {
            "first_images": rgb_to_tensor(self.images[v, 0], device),
            "images": rgb_to_tensor(self.images[v, t], device),
            "first_b": torch.from_numpy(np.nan_to_num(self.centres_px[v, 0])).float().to(device),
            "b": torch.from_numpy(np.nan_to_num(self.centres_px[v, t])).float().to(device),
            "mask": torch.from_numpy(self.mask[v]).to(device),
        }

    def sample(
        self, rng: np.random.Generator, batch: int, horizon: int = 1, device: str = "cpu"
    ) -> dict:
        videos, starts = self._starts(rng, batch, horizon)
        return self.windows(videos, starts, horizon, device)
