"""A collection larger than memory trains from its shards (issue 27): `ShardImages` gives the
same windows as the in-memory loader, and its cache stays within its budget."""

import numpy as np
import pytest

from ocmpc_core.shard_images import ShardImages
from ocmpc_core.transition_data import TransitionData

pytestmark = pytest.mark.slow  # collects a tiny dataset (session fixture)


def test_streamed_images_index_like_the_array(tiny_folder):
    memory = TransitionData.load(tiny_folder / "train")
    streamed = TransitionData.load(tiny_folder / "train", in_memory_limit_bytes=0)
    assert isinstance(streamed.images, ShardImages) and isinstance(memory.images, np.ndarray)
    assert streamed.images.shape == memory.images.shape and len(streamed.images) == memory.videos
    assert streamed.images.nbytes == memory.images.nbytes
    for key in ("centres_px", "actions_px", "mask", "video_index"):
        np.testing.assert_array_equal(getattr(streamed, key), getattr(memory, key))
    rng = np.random.default_rng(0)
    v, t = rng.integers(0, memory.videos, (5, 1)), rng.integers(0, memory.steps + 1, (5, 3))
    np.testing.assert_array_equal(streamed.images[v, t], memory.images[v, t])
    np.testing.assert_array_equal(streamed.images[3], memory.images[3])
    np.testing.assert_array_equal(streamed.images[-1, -2], memory.images[-1, -2])
    np.testing.assert_array_equal(streamed.images[np.array([2, 0])], memory.images[[2, 0]])
    with pytest.raises(IndexError):
        streamed.images[memory.videos, 0]


def test_training_batches_are_the_same_from_the_shards(tiny_folder):
    memory = TransitionData.load(tiny_folder / "train")
    streamed = TransitionData.load(tiny_folder / "train", in_memory_limit_bytes=0)
    for horizon in (1, 3):
        a = memory.sample(np.random.default_rng(horizon), 8, horizon)
        b = streamed.sample(np.random.default_rng(horizon), 8, horizon)
        for key in a:
            assert np.array_equal(a[key].numpy(), b[key].numpy()), key
    a, b = (d.sample_pairs(np.random.default_rng(9), 6) for d in (memory, streamed))
    assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a)


def test_the_frame_cache_stays_within_its_budget(tiny_folder):
    streamed = TransitionData.load(tiny_folder / "train", in_memory_limit_bytes=0)
    images = streamed.images
    images.cache_bytes = 10 * images.frame_bytes
    rng = np.random.default_rng(1)
    for _ in range(20):
        images[rng.integers(0, len(images), 4), rng.integers(0, images.shape[1], 4)]
        assert len(images._cache) * images.frame_bytes <= images.cache_bytes
    reads = images.reads
    images[0, 0], images[0, 0]  # a frame just read comes from the cache
    assert images.reads <= reads + 1


def test_a_streamed_collection_is_not_joined_with_another(tiny_folder):
    from ocmpc_core.push_dataset import DatasetError

    with pytest.raises(DatasetError, match="cannot be joined"):
        TransitionData.load([tiny_folder / "train", tiny_folder / "val"], in_memory_limit_bytes=0)
