"""Random-push data collection: schema round trip, resumable shards, the two push protocols,
real-data reader.
"""

import json
import os
import signal
import subprocess
import sys
import time

import cv2
import h5py
import numpy as np
import pytest

from ocmpc_core.push_dataset import (
    DatasetError,
    complete_shards,
    open_shard,
    read_pushing_dataset,
    shard_info,
    write_meta,
    write_shard,
)
from ocmpc_perception.background_subtraction import foreground_mask
from ocmpc_recording.appendix_a import appendix_a_push
from ocmpc_sim_bridge.push_sampling import random_push


def _video(n_objects, steps=3, size=8, index=0):
    rng = np.random.default_rng(index)
    return {
        "images": rng.integers(0, 256, (steps + 1, size, size, 3), dtype=np.uint8),
        "actions_m": rng.random((steps, 2, 2)),
        "actions_px": rng.random((steps, 2, 2)) * size,
        "executed": np.ones(steps, bool),
        "centres_m": rng.random((steps + 1, n_objects, 2)),
        "centres_px": rng.random((steps + 1, n_objects, 2)),
        "yaw": rng.random((steps + 1, n_objects)),
        "ids": np.arange(n_objects),
        "n_objects": n_objects,
        "video_index": index,
        "seed": 100 + index,
        "objects_json": json.dumps([{"shape": "l"}] * n_objects),
    }


def test_schema_round_trip_pads_absent_objects(tmp_path):
    videos = [_video(1, index=0), _video(2, index=1)]
    attrs = {
        "camera_K": np.eye(3),
        "T_base_camera": np.eye(4),
        "image_width": 8,
        "image_height": 8,
        "table_z": 0.0,
        "envelope": "{}",
        "protocol": "synthetic",
    }
    write_shard(tmp_path / "shard-00000.h5", videos, attrs, with_depth=False)
    assert list(complete_shards(tmp_path)) == [0] and not list(tmp_path.glob("*.partial"))
    info = shard_info(tmp_path / "shard-00000.h5")
    assert (info.videos, info.steps, info.max_objects, info.image_size) == (2, 3, 2, (8, 8))
    with open_shard(tmp_path / "shard-00000.h5") as f:
        np.testing.assert_array_equal(f["images"][1], videos[1]["images"])
        np.testing.assert_allclose(
            f["centres_px"][0, :, 0], videos[0]["centres_px"][:, 0], rtol=1e-6
        )
        assert np.isnan(f["centres_px"][0, :, 1]).all() and f["ids"][0].tolist() == [0, -1]
        assert (
            f["n_objects"][:].tolist() == [1, 2]
            and json.loads(f["objects_json"][1])[0]["shape"] == "l"
        )
        np.testing.assert_array_equal(f.attrs["T_base_camera"], np.eye(4))


def test_unreadable_or_foreign_shards_are_named(tmp_path):
    bad = tmp_path / "shard-00000.h5"
    bad.write_bytes(b"not hdf5 at all")
    with pytest.raises(DatasetError, match="shard-00000.h5: not a readable HDF5"):
        open_shard(bad)
    with h5py.File(tmp_path / "shard-00001.h5", "w") as f:
        f.attrs["schema_version"] = 99
    with pytest.raises(DatasetError, match="schema_version 99"):
        open_shard(tmp_path / "shard-00001.h5")


def test_meta_refuses_a_resume_with_other_settings(tmp_path):
    write_meta(tmp_path, {"videos": 4, "steps": 3})
    write_meta(tmp_path, {"videos": 4, "steps": 3})
    with pytest.raises(DatasetError, match="other settings"):
        write_meta(tmp_path, {"videos": 4, "steps": 5})


def _collect_cmd(out):
    return [
        sys.executable,
        "-m",
        "ocmpc_sim_bridge.collect",
        "--out",
        str(out),
        "--videos",
        "12",
        "--steps",
        "4",
        "--videos-per-shard",
        "2",
        "--workers",
        "1",
        "--seed",
        "3",
    ]


def _read_all(folder):
    data = {}
    for _, path in complete_shards(folder).items():
        with open_shard(path) as f:
            for key in ("images", "actions_m", "centres_px", "video_index"):
                data.setdefault(key, []).append(f[key][:])
    return {k: np.concatenate(v) for k, v in data.items()}


@pytest.mark.slow
def test_killed_collection_resumes_without_broken_or_duplicate_records(tmp_path):
    env = dict(os.environ, MUJOCO_GL="egl")
    killed = tmp_path / "killed"
    proc = subprocess.Popen(
        _collect_cmd(killed), env=env, stderr=subprocess.DEVNULL, start_new_session=True
    )
    deadline = time.monotonic() + 60
    while not complete_shards(killed) and time.monotonic() < deadline:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    first = complete_shards(killed)
    assert first and len(first) < 6, "the run should have been killed part-way"
    subprocess.run(_collect_cmd(killed), env=env, check=True, capture_output=True)
    assert not list(killed.glob("*.partial"))
    resumed = _read_all(killed)
    assert sorted(resumed["video_index"].tolist()) == list(range(12))
    clean = tmp_path / "clean"
    subprocess.run(_collect_cmd(clean), env=env, check=True, capture_output=True)
    reference = _read_all(clean)
    order_a, order_b = np.argsort(resumed["video_index"]), np.argsort(reference["video_index"])
    for key in ("images", "actions_m", "centres_px"):
        np.testing.assert_array_equal(resumed[key][order_a], reference[key][order_b])


def test_collect_refuses_bad_arguments(tmp_path):
    r = subprocess.run(
        [*_collect_cmd(tmp_path / "x")[:5], "--objects", "0,7"], capture_output=True, text=True
    )
    assert r.returncode == 2 and "--objects must be in 1..4" in r.stderr


def test_random_pushes_start_off_objects_and_move_them(cell):
    rng = np.random.default_rng(0)
    cell.reset(seed=1, n_objects=2)
    moved = 0
    for _ in range(40):
        before = cell.poses()
        start, end = random_push(before[:, :2], cell.config.envelope, rng, cell.occupied)
        assert not cell.occupied(start)
        assert cell.push(start, end).executed
        moved += np.linalg.norm(cell.poses()[:, :2] - before[:, :2], axis=1).max() > 0.002
    assert moved >= 20, f"only {moved}/40 random pushes moved an object"


def test_appendix_a_push_goes_through_an_object_from_off_it(cell):
    rng = np.random.default_rng(0)
    cell.reset(seed=2, n_objects=2)
    background = cell.background_image()
    for _ in range(10):
        frame = cell.render()
        mask = foreground_mask(frame.rgb, background)
        assert (
            mask == (frame.segmentation > 0)
        ).mean() > 0.98  # background subtraction finds the objects
        start, end = appendix_a_push(
            mask, frame.depth, cell.camera, cell.config.envelope, rng
        )
        mid = cell.camera.project([[*(start + end) / 2, cell.config.table_z]])[0]
        u0, v0 = np.rint(cell.camera.project([[*start, cell.config.table_z]])[0]).astype(int)
        assert not mask[v0, u0]
        assert mask[
            max(0, int(mid[1]) - 2) : int(mid[1]) + 3, max(0, int(mid[0]) - 2) : int(mid[0]) + 3
        ].any()
        cell.push(start, end)


def test_pushing_dataset_reader(tmp_path):
    for name in ("a.png", "b.png"):
        cv2.imwrite(str(tmp_path / name), np.zeros((4, 4, 3), np.uint8))
    (tmp_path / "data.txt").write_text(
        "# start end sx sy ex ey\na.png b.png 1 2 3.5 4\n\nb.png a.png 0 0 1 1\n"
    )
    records = read_pushing_dataset(tmp_path)
    assert (
        len(records) == 2
        and records[0].end_px.tolist() == [3.5, 4.0]
        and records[1].start_image.name == "b.png"
    )
    (tmp_path / "data.txt").write_text("a.png b.png 1 2 3\n")
    with pytest.raises(DatasetError, match=r"data.txt:1: expected 6 fields"):
        read_pushing_dataset(tmp_path)
    (tmp_path / "data.txt").write_text("a.png missing.png 1 2 3 4\n")
    with pytest.raises(DatasetError, match="missing.png does not exist"):
        read_pushing_dataset(tmp_path)
    (tmp_path / "data.txt").write_text("a.png b.png 1 x 3 4\n")
    with pytest.raises(DatasetError, match="not numbers"):
        read_pushing_dataset(tmp_path)
