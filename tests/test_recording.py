"""Recording cores without ROS: videos assembled from frames, pushes and answers; the folder they
go to; the depth mask the random pusher decides on."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ocmpc_core.camera_model import CameraModel
from ocmpc_core.push_answer import Outcome, PushAnswer
from ocmpc_core.push_dataset import DatasetError, complete_shards, open_shard
from ocmpc_core.push_envelope import PushEnvelope
from ocmpc_core.transition_data import TransitionData
from ocmpc_recording.appendix_a import appendix_a_push, depth_object_mask
from ocmpc_recording.video_recorder import RecordedFrame, RecordingFolder, VideoRecorder

SIZE = 32


def _camera() -> CameraModel:
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down
    T[:3, 3] = [0.65, 0.0, 0.6]
    return CameraModel.from_vertical_fov(SIZE, SIZE, 53.8, T)


def _frame(t: float, xy=(0.6, 0.0)) -> RecordedFrame:
    rgb = np.full((SIZE, SIZE, 3), int(t * 10) % 255, np.uint8)
    centres = np.array([xy])
    return RecordedFrame(t, rgb, np.full((SIZE, SIZE), 0.6, np.float32), centres,
                         _camera().project([[*xy, 0.0]]))


def test_a_video_takes_the_frame_before_each_push_and_the_one_its_answer_names():
    rec = VideoRecorder(2, _camera())
    assert rec.frame(_frame(1.0)) == (None, None)
    assert rec.push(1.5, (0.6, 0.0), (0.62, 0.0), now_s=0) is None
    rec.frame(_frame(2.0))  # the arm is moving: not an after-frame
    rec.answered(PushAnswer(Outcome.DONE, 1.5, 3.0))
    rec.frame(_frame(2.5))  # still before the named frame
    assert rec.frame(_frame(3.0)) == (None, None)
    rec.push(3.5, (0.62, 0.0), (0.6, 0.0), now_s=1)
    rec.answered(PushAnswer(Outcome.NOT_EXECUTED, 3.5, None))  # not executed: the next frame
    video, reason = rec.frame(_frame(3.7))
    assert reason is None and video is not None
    assert video["images"][:, 0, 0, 0].tolist() == [10, 30, 37]  # frames at 1.0, 3.0, 3.7
    assert video["executed"].tolist() == [True, False]
    assert video["actions_m"].shape == (2, 2, 2) and video["centres_px"].shape == (3, 1, 2)
    assert np.allclose(video["actions_px"][0, 0], _camera().project([[0.6, 0.0, 0.0]])[0])
    assert rec.frames == [] and rec.pending is None


def test_a_push_sent_before_the_last_ones_after_frame_waits_and_needs_a_frame_before_it():
    rec = VideoRecorder(3, _camera())
    rec.frame(_frame(1.0))
    rec.push(1.5, (0.6, 0.0), (0.62, 0.0), now_s=0)
    rec.answered(PushAnswer(Outcome.DONE, 1.5, 2.0))
    rec.push(2.2, (0.6, 0.0), (0.62, 0.0), now_s=0)  # segmentation still busy with frame 2.0
    rec.answered(PushAnswer(Outcome.DONE, 2.2, 3.0))
    rec.frame(_frame(2.0))  # push 1's after-frame (before push 2): kept
    assert len(rec.pushes) == 1 and rec.pending.stamp_s == 2.2
    rec.push(3.2, (0.6, 0.0), (0.62, 0.0), now_s=0)
    rec.answered(PushAnswer(Outcome.DONE, 3.2, 4.0))
    # push 2's after-frame never came before push 3 was sent: what push 2 did is unknown
    video, reason = rec.frame(_frame(3.5))
    assert video is None and "no frame between" in reason and rec.pushes == []


def test_unanswered_and_overlapping_pushes_discard_the_video_in_progress():
    rec = VideoRecorder(5, _camera(), timeout_s=10.0)
    assert "no frame before" in rec.push(0.5, (0, 0), (0, 0), now_s=0)
    rec.frame(_frame(1.0))
    rec.push(1.5, (0.6, 0.0), (0.62, 0.0), now_s=100.0)
    assert rec.tick(105.0) is None
    assert "no status" in rec.tick(111.0) and rec.pending is None
    rec.push(2.0, (0.6, 0.0), (0.62, 0.0), now_s=200.0)
    # a push sent before the last one's answer: held; the answer's after-frame (taken after the
    # new push was sent) shows they overlapped, and the video goes
    assert rec.push(2.5, (0.6, 0.0), (0.62, 0.0), now_s=201.0) is None
    rec.answered(PushAnswer(Outcome.DONE, 2.0, 3.0))
    assert "no frame between" in rec.frame(_frame(3.0))[1] and rec.pending is None
    rec.frame(_frame(4.0))
    rec.push(4.5, (0.6, 0.0), (0.62, 0.0), now_s=300.0)
    rec.push(4.6, (0.6, 0.0), (0.62, 0.0), now_s=300.1)
    assert "before the answer" in rec.push(4.7, (0.6, 0.0), (0.62, 0.0), now_s=300.2)


def test_the_next_push_taken_before_the_last_ones_answer_is_kept():
    """The executor answers (after-frame 2.0), the pusher sees that frame and sends the next
    push; a busy recorder takes the push before the answer (two topics, no order between them)
    and the frame after both (segmentation's view comes later): both pushes recorded."""
    rec = VideoRecorder(2, _camera(), timeout_s=10.0)
    rec.frame(_frame(1.0))
    rec.push(1.5, (0.6, 0.0), (0.62, 0.0), now_s=0)
    assert rec.push(2.5, (0.7, 0.0), (0.72, 0.0), now_s=1.0) is None  # before the answer
    rec.answered(PushAnswer(Outcome.DONE, 1.5, 2.0))
    assert rec.frame(_frame(2.0)) == (None, None)  # push 1's after-frame, push 2's before
    rec.answered(PushAnswer(Outcome.DONE, 2.5, 3.0))
    video, why = rec.frame(_frame(3.0))
    assert why is None and video is not None
    assert np.allclose(video["actions_m"][:, 0, 0], [0.6, 0.7])


def test_the_folder_numbers_videos_on_and_drops_a_killed_write(tmp_path):
    meta = {"pushes_per_video": 2, "depth": True, "schema_version": 1}
    folder = RecordingFolder(tmp_path, meta)
    rec = VideoRecorder(2, _camera())
    env = '{"x_min": 0.43}'
    for k in range(2):
        rec.frame(_frame(10 * k + 1.0))
        for i in range(2):
            rec.push(10 * k + 1.5 + i, (0.6, 0.0), (0.62, 0.0), now_s=0)
            rec.answered(PushAnswer(Outcome.DONE, 10 * k + 1.5 + i, 10 * k + 2.0 + i))
            video, _ = rec.frame(_frame(10 * k + 2.0 + i, (0.6 + 0.01 * i, 0.0)))
        folder.write(video, _camera(), 0.0, env, source=_camera())
    (tmp_path / "shard-00002.h5.partial").write_bytes(b"half a video")
    again = RecordingFolder(tmp_path, meta)  # a restarted recorder
    assert again.next_index == 2 and not list(tmp_path.glob("*.partial"))
    assert sorted(complete_shards(tmp_path)) == [0, 1]
    with open_shard(complete_shards(tmp_path)[1]) as f:
        assert f["video_index"][0] == 1 and f["depth"].shape == (1, 3, SIZE, SIZE)
        assert f.attrs["protocol"] == "graph_recording" and f.attrs["source_width"] == SIZE
    data = TransitionData.load(tmp_path)  # trains like collect's shards
    assert data.videos == 2 and data.steps == 2
    with pytest.raises(DatasetError, match="other settings"):
        RecordingFolder(tmp_path, {**meta, "pushes_per_video": 3})


def test_the_depth_mask_finds_objects_and_leaves_out_the_robot():
    cam = _camera()
    table = np.full((SIZE, SIZE), 0.6, np.float32)  # the table, 0.6 m below the camera
    depth = table.copy()
    depth[10:14, 8:12] = 0.565  # a 3.5 cm block
    depth[20:30, 20:24] = 0.35  # the arm: 25 cm above the table
    mask, n = depth_object_mask(depth, cam, 0.0, min_area_px=4)
    assert n == 1 and mask[10:14, 8:12].all() and not mask[20:30, 20:24].any()
    empty, none = depth_object_mask(table, cam, 0.0, min_area_px=4)
    assert none == 0 and not empty.any()
    rng = np.random.default_rng(0)
    env = PushEnvelope(0.3, 1.0, -0.4, 0.4, 0.08)
    start, end = appendix_a_push(mask, depth, cam, env, rng, clearance_px=2)
    u, v = np.rint(cam.project([[*start, 0.0]])[0]).astype(int)
    assert not mask[max(v - 1, 0):v + 2, max(u - 1, 0):u + 2].any()  # off the block, with room
    assert appendix_a_push(empty, table, cam, env, rng) is None


def _pushing_dataset(cell, folder: Path, pushes: int = 4) -> list[np.ndarray]:
    """A Pushing-Dataset folder from the sim cell (PNG pairs + data.txt + a camera file); the true
    object pixels of each image."""
    import cv2
    import yaml

    from ocmpc_sim_bridge.push_sampling import random_push

    folder.mkdir(parents=True)
    rng = np.random.default_rng(4)
    cell.reset(seed=7, n_objects=2)
    cam, z = cell.camera, cell.config.table_z
    truth, lines = [], []
    for t in range(pushes + 1):
        cv2.imwrite(str(folder / f"img_{t:03d}.png"), cell.render().rgb[:, :, ::-1])
        truth.append(np.array([s.pixel for s in cell.object_states()]))
        if t == pushes:
            break
        centres = np.array([s.xy for s in cell.object_states()])
        start, end = random_push(centres, cell.config.envelope, rng, cell.occupied)
        (su, sv), (eu, ev) = cam.project([[*start, z], [*end, z]])
        lines.append(f"img_{t:03d}.png img_{t + 1:03d}.png {su:.2f} {sv:.2f} {eu:.2f} {ev:.2f}")
        cell.push(start, end)
    (folder / "data.txt").write_text("# start end sx sy ex ey\n" + "\n".join(lines) + "\n")
    (folder / "camera.yaml").write_text(yaml.safe_dump({
        "image_width": cam.width, "image_height": cam.height,
        "camera_matrix": {"rows": 3, "cols": 3, "data": cam.K.ravel().tolist()},
        "T_base_camera": cam.T_base_camera.tolist()}))
    return truth


@pytest.mark.slow
def test_a_pushing_dataset_folder_imports_into_shards_that_train(cell, tmp_path, capsys):
    from ocmpc_recording.import_pushing_dataset import main as import_pushing_dataset
    from ocmpc_training.train_forward import main as train_forward

    src, out = tmp_path / "pushing", tmp_path / "shards"
    truth = _pushing_dataset(cell, src)
    assert import_pushing_dataset(["--src", str(src), "--out", str(out),
                                   "--camera-info", str(src / "camera.yaml")]) == 0
    data = TransitionData.load(out)
    assert (data.videos, data.steps) == (1, 4)  # the pairs chain into one video
    assert data.image_size == 128 and data.mask.sum() == 2
    got, ids = data.centres_px[0], None
    for t, true_px in enumerate(truth):  # centres by segmentation, ids kept across the video
        err = np.linalg.norm(got[t][None] - true_px[:, None], axis=-1)  # (true, detected)
        assert err.min(axis=1).max() < 3.0
        ids = err.argmin(1) if ids is None else ids
        assert (err.argmin(1) == ids).all() and len(set(ids)) == 2
    assert np.linalg.norm(np.diff(data.centres_px[0], axis=0), axis=-1).max() > 1.0  # moved
    model = tmp_path / "tiny_model"
    assert train_forward(["--data", str(out), "--val-data", str(out), "--out", str(model),
                          "--work", str(tmp_path / "work"), "--steps", "3", "--batch", "2",
                          "--val-every", "3", "--encoder-width", "4", "--feature-dim", "8"]) == 0
    assert model.with_suffix(".safetensors").is_file()
    # fine-tuning from those weights on the same and a second folder (mixed data)
    tuned = tmp_path / "tuned"
    assert train_forward(["--data", str(out), str(out), "--val-data", str(out), "--init",
                          str(model), "--out", str(tuned), "--work", str(tmp_path / "work2"),
                          "--steps", "2", "--batch", "2", "--val-every", "2"]) == 0
    card = tuned.with_suffix(".md").read_text()
    assert f"Initialised from `{model}` (trained on `{out}`: 1 videos x 4 pushes, 3 steps" in card
    # no make target is claimed unless the run says it is one's (OCMPC_MAKE_TARGET)
    assert card.count(f"`{out}`") == 3 and "(part of `make" not in card


@pytest.mark.parametrize("line, message", [
    ("img_000.png img_001.png 1 2 3", ":2: expected 6 fields"),
    ("img_000.png img_001.png 1 2 x 4", ":2: push coordinates are not numbers"),
    ("img_000.png missing.png 1 2 3 4", ":2: image .*missing.png does not exist"),
    ("img_000.png broken.png 1 2 3 4", ":2: image .*broken.png cannot be read"),
])
def test_import_errors_name_the_line(cell, tmp_path, capsys, line, message):
    import re

    from ocmpc_recording.import_pushing_dataset import main as import_pushing_dataset

    src = tmp_path / "pushing"
    _pushing_dataset(cell, src, pushes=1)
    (src / "broken.png").write_bytes(b"not a png")
    (src / "data.txt").write_text("# header\n" + line + "\n")
    code = import_pushing_dataset(["--src", str(src), "--out", str(tmp_path / "out"),
                                   "--camera-info", str(src / "camera.yaml")])
    err = capsys.readouterr().err
    assert code == 2 and re.search(message, err), err
    assert not list((tmp_path / "out").glob("shard-*.h5"))  # nothing half-written


def test_a_camera_file_missing_its_extrinsics_is_refused(tmp_path):
    from ocmpc_recording.import_pushing_dataset import read_camera_file

    path = tmp_path / "camera.yaml"
    path.write_text("image_width: 64\nimage_height: 64\nK: [50, 0, 32, 0, 50, 32, 0, 0, 1]\n")
    with pytest.raises(DatasetError, match="T_base_camera"):
        read_camera_file(path)


def test_collections_of_other_lengths_and_object_counts_mix_into_one():
    def data(videos, steps, objects, first_index):
        rng = np.random.default_rng(steps)
        return TransitionData(
            images=rng.integers(0, 255, (videos, steps + 1, 8, 8, 3), dtype=np.uint8),
            centres_px=rng.random((videos, steps + 1, objects, 2), dtype=np.float32),
            centres_m=rng.random((videos, steps + 1, objects, 2), dtype=np.float32),
            actions_px=rng.random((videos, steps, 2, 2), dtype=np.float32),
            mask=np.ones((videos, objects), bool),
            video_index=np.arange(first_index, first_index + videos),
            K=np.eye(3), T_base_camera=np.eye(4))

    sim, rec = data(2, 7, 1, 0), data(3, 3, 2, 100)
    both = TransitionData.concat([sim, rec])
    assert both.steps == 3 and both.videos == 2 * 2 + 3  # 7 pushes: two pieces of 3, one left
    assert both.mask.shape == (7, 2) and both.mask[:4, 1].sum() == 0 and both.mask[4:].all()
    # the second piece of sim video 0 starts where the first ended
    assert (both.images[1, 0] == sim.images[0, 3]).all()
    assert (both.actions_px[1] == sim.actions_px[0, 3:6]).all()
    assert both.video_index.tolist() == [0, 0, 1, 1, 100, 101, 102]
    with pytest.raises(DatasetError, match="image sizes"):
        TransitionData.concat([sim, replace(rec, images=rec.images[:, :, :4, :4])])
    # a frame where segmentation missed an object is in no training window or pair
    rec.centres_px[1, 2, 0] = np.nan
    rec.images[1, 2] = 0  # a frame no other looks like
    rng = np.random.default_rng(0)
    starts = [rec._starts(rng, 64, 1) for _ in range(5)]
    assert not any(((v == 1) & ((t == 1) | (t == 2))).any() for v, t in starts)
    pairs = [rec.sample_pairs(rng, 16)["images"].numpy() for _ in range(10)]
    assert all((p.reshape(16, -1).max(1) > 0).all() for p in pairs)


def test_object_ids_continue_through_a_video_when_segmentation_swaps_them():
    from ocmpc_recording.video_recorder import continuity_order

    prev = np.array([[10.0, 10.0], [30.0, 10.0], [50.0, 50.0]])
    swapped = prev[[1, 0, 2]] + 1.5
    assert continuity_order(prev, swapped).tolist() == [1, 0, 2]
    assert continuity_order(prev, prev + 2.0).tolist() == [0, 1, 2]
    unseen = swapped.copy()
    unseen[0] = np.nan  # object 1 not seen: the others still find their rows
    order = continuity_order(prev, unseen)
    assert order[0] == 1 and order[2] == 2
    rec = VideoRecorder(2, _camera())
    rec.frame(_frame(1.0))
    a = RecordedFrame(1.0, rec.last.rgb, None, np.array([[0.60, 0.0], [0.70, 0.0]]),
                      np.array([[20.0, 16.0], [28.0, 16.0]]))
    rec.last = a
    rec.push(1.5, (0.6, 0.0), (0.62, 0.0), now_s=0)
    rec.answered(PushAnswer(Outcome.DONE, 1.5, 2.0))
    b = RecordedFrame(2.0, a.rgb, None, a.centres_m[::-1] + 0.001, a.centres_px[::-1] + 1.0)
    rec.frame(b)  # segmentation gave the ids the other way round
    assert np.allclose(rec.frames[1].centres_px, a.centres_px + 1.0)
    assert np.allclose(rec.frames[1].centres_m, a.centres_m + 0.001)
