"""A collection's images left in its shards and read as batches ask for them, so a dataset larger
than memory (the paper's 600,000 pushes at 128 px: ~30 GB of frames) trains within a bounded
memory: `TransitionData.load` uses it above its in-memory limit.

`ShardImages` indexes like the (V, T+1, H, W, 3) uint8 array it stands for, for the ways the
trainers and evaluators index it: `images[v]`, `images[v, t]` with integers or integer arrays
(broadcast together, as numpy does). Frames are read per video in one h5py call each (the span of
the frames asked for; the shards store one frame per lzf chunk) and kept in an LRU cache of
`cache_bytes`; h5py files
are opened per process, so forked or spawned training workers each open their own.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from pathlib import Path

import numpy as np

from .push_dataset import open_shard


class ShardImages:
    def __init__(self, videos: list[tuple[Path, int]], frame_shape: tuple[int, ...],
                 frames: int, cache_bytes: int = 512 << 20) -> None:
        """`videos`: (shard path, index within the shard) of each video, in dataset order."""
        self.videos = list(videos)
        self.shape = (len(self.videos), frames, *frame_shape)
        self.dtype = np.dtype(np.uint8)
        self.frame_bytes = int(np.prod(frame_shape))
        self.cache_bytes = cache_bytes
        self._cache: OrderedDict[tuple[int, int], np.ndarray] = OrderedDict()
        self._files: dict[Path, object] = {}
        self._pid = os.getpid()
        self.reads = 0  # h5py reads so far (how often the cache missed)

    def __len__(self) -> int:
        return self.shape[0]

    @property
    def nbytes(self) -> int:
        """What the images would take in memory."""
        return int(np.prod(self.shape))

    def __getitem__(self, key) -> np.ndarray:
        key = key if isinstance(key, tuple) else (key,)
        if len(key) > 2:
            raise IndexError("ShardImages takes [videos] or [videos, frames]")
        v = np.asarray(key[0])
        t = np.asarray(key[1]) if len(key) == 2 else None
        if t is None:  # whole videos
            v, t = np.broadcast_arrays(v[..., None], np.arange(self.shape[1]))
        else:
            v, t = np.broadcast_arrays(v, t)
        if v.dtype.kind not in "iu" or t.dtype.kind not in "iu":
            raise IndexError("ShardImages takes integer indices")
        v = np.where(v < 0, v + self.shape[0], v)
        t = np.where(t < 0, t + self.shape[1], t)
        if (v >= self.shape[0]).any() or (t >= self.shape[1]).any() or (v < 0).any() \
                or (t < 0).any():
            raise IndexError(f"index out of range for images of shape {self.shape}")
        frames = self._frames(v.ravel(), t.ravel())
        return frames.reshape(*v.shape, *self.shape[2:])

    def _frames(self, v: np.ndarray, t: np.ndarray) -> np.ndarray:
        out = np.empty((len(v), *self.shape[2:]), np.uint8)
        missing: dict[int, list[int]] = {}  # video -> positions in `out` still to fill
        for i, (vi, ti) in enumerate(zip(v.tolist(), t.tolist())):
            frame = self._cache.get((vi, ti))
            if frame is None:
                missing.setdefault(vi, []).append(i)
            else:
                self._cache.move_to_end((vi, ti))
                out[i] = frame
        for vi, positions in missing.items():  # one read per video: the frames' span, as a slice
            path, local = self.videos[vi]  # (h5py's fancy indexing is several times slower)
            ts = t[positions]
            lo, hi = int(ts.min()), int(ts.max()) + 1
            block = self._dataset(path)[local, lo:hi]
            self.reads += 1
            out[positions] = block[ts - lo]
            for ti in np.unique(ts).tolist():
                self._remember((vi, ti), block[ti - lo])
        return out

    def _remember(self, key: tuple[int, int], frame: np.ndarray) -> None:
        self._cache[key] = frame
        self._cache.move_to_end(key)
        while len(self._cache) * self.frame_bytes > self.cache_bytes and len(self._cache) > 1:
            self._cache.popitem(last=False)

    def _dataset(self, path: Path):
        """The shard's `images` dataset, looked up in its (once opened) file on every read: a
        dataset object kept open grows memory without bound as its chunks are read (measured:
        +1.6 GB over 200 batches of 64 across 400 shards; a fresh lookup stays at its cache)."""
        if self._pid != os.getpid():  # a new process: its own handles
            self._files, self._pid = {}, os.getpid()
        if path not in self._files:
            self._files[path] = open_shard(path)
        return self._files[path]["images"]

    def __getstate__(self) -> dict:  # to a spawned worker: no handles, no cache
        state = dict(self.__dict__)
        state["_files"], state["_cache"] = {}, OrderedDict()
        return state
