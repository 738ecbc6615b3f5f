"""The goal match (which goal object is which table object, what is wrong) and the saved goal file:
pure cores, no ROS."""

import numpy as np
import pytest

from ocmpc_bringup.goal_file import GoalFileError, GoalImage, load_goal, save_goal, sidecar
from ocmpc_core.camera_model import CameraModel, pose_matrix
from ocmpc_perception.goal_match import colour_name, draw_goal_match, match_goal
from ocmpc_perception.segmentation import Detection

RGB = {"red": (200, 30, 30), "green": (30, 180, 40), "blue": (30, 50, 200),
       "dark red": (170, 20, 25), "yellow": (220, 210, 30)}
HUE = {"red": 179.0, "green": 63.0, "blue": 116.0, "dark red": 178.5, "yellow": 28.0}


def det(colour: str, u: float, v: float, area: int = 200) -> Detection:
    return Detection(np.array([u, v]), np.array([0.5 + u / 1000, v / 1000, 0.035]), area,
                     np.array(RGB[colour], float), HUE[colour])


TABLE = [det("red", 30, 40), det("green", 80, 50), det("blue", 60, 100)]


@pytest.mark.parametrize("case, goal, goal_of, extra, contested, usable", [
    ("same objects, moved", [det("red", 35, 45), det("green", 70, 55), det("blue", 60, 90)],
     [0, 1, 2], [], [], True),
    ("permuted order", [det("blue", 10, 10), det("red", 90, 90), det("green", 50, 50)],
     [1, 2, 0], [], [], True),
    ("one missing", [det("red", 35, 45), det("blue", 60, 90)], [0, None, 1], [], [], False),
    ("one extra", [det("red", 35, 45), det("green", 70, 55), det("blue", 60, 90),
                   det("yellow", 20, 100)], [0, 1, 2], [3], [], False),
    ("two alike", [det("red", 35, 45), det("dark red", 70, 55), det("blue", 60, 90)],
     [0, 1, 2], [], [(0, [0, 1])], True),
])
def test_goal_match_table(case, goal, goal_of, extra, contested, usable):
    m = match_goal(TABLE, goal)
    assert (m.goal_of, m.extra, m.contested, m.usable) == (goal_of, extra, contested, usable), case
    problems = m.problems(TABLE, goal)
    assert len(problems) == goal_of.count(None) + len(extra) + len(contested), problems
    if None in goal_of:  # the sentence names the object without a goal, its colour and place
        i = goal_of.index(None)
        assert f"object {i} (green, at (0.58, 0.05) m) has no goal object" in problems[0]
    if extra:
        assert "goal object 3 (yellow" in problems[0] and "matches no object" in problems[0]
    if contested:
        assert "goal objects 0, 1 all look most like object 0 (red" in problems[0]


def test_colour_names_and_the_match_picture():
    assert [colour_name(d) for d in TABLE] == ["red", "green", "blue"]
    grey = Detection(np.zeros(2), np.full(3, np.nan), 10, np.array([120.0, 118, 125]), 100.0)
    assert colour_name(grey) == "grey"
    goal = [det("red", 35, 45), det("blue", 60, 90)]  # green missing
    m = match_goal(TABLE, goal)
    view = np.full((128, 128, 3), 90, np.uint8)
    picture = draw_goal_match(view, [*TABLE[:2], None], goal, m)  # object 2 unseen now
    assert picture.shape == (512, 512, 3) and picture.dtype == np.uint8
    red = (picture[..., 0] > 200) & (picture[..., 1] < 60)
    green = (picture[..., 1] > 170) & (picture[..., 0] < 30)
    # object 1 (no goal) is drawn in red around its centre, object 0's arrow in green
    near = lambda mask, u, v, r: mask[4 * v - r : 4 * v + r, 4 * u - r : 4 * u + r]  # noqa: E731
    assert near(red, 80, 50, 16).any() and not near(green, 80, 50, 14).any()
    assert near(green, 30, 40, 16).any()


def _camera() -> CameraModel:
    K = np.array([[540.0, 0, 479.5], [0, 540.0, 269.5], [0, 0, 1]])
    return CameraModel(K, 960, 540, pose_matrix([0.65, 0.0, 0.9], [1.0, 0.0, 0.0, 0.0]))


def test_a_goal_file_round_trips_losslessly(tmp_path):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (540, 960, 3), dtype=np.uint8)
    poses = np.array([[0.6, 0.1, 0.035, 0.3], [0.7, -0.05, 0.035, -1.2]])
    png, side = save_goal(GoalImage(rgb, tmp_path / "g" / "goal.png", 12.5, "cam", _camera(),
                                    poses))
    assert side == sidecar(png) == tmp_path / "g" / "goal.yaml"
    text = side.read_text()
    assert "camera_matrix" in text and "image_width: 960" in text  # calibration-file layout
    back = load_goal(png)
    np.testing.assert_array_equal(back.rgb, rgb)
    assert (back.stamp_s, back.frame_id) == (12.5, "cam")
    np.testing.assert_allclose(back.camera.K, _camera().K)
    np.testing.assert_allclose(back.camera.T_base_camera, _camera().T_base_camera, atol=1e-9)
    np.testing.assert_allclose(back.true_poses, poses)
    side.unlink()  # a photo from elsewhere: no calibration, no ground truth
    alone = load_goal(png)
    assert alone.camera is None and alone.true_poses is None


def test_bad_goal_files_are_refused_naming_the_file(tmp_path):
    rgb = np.zeros((540, 960, 3), np.uint8)
    with pytest.raises(GoalFileError, match=r"goal\.jpg: a goal image is saved as PNG"):
        save_goal(GoalImage(rgb, tmp_path / "goal.jpg"))
    with pytest.raises(GoalFileError, match=r"nothere\.png: no such file"):
        load_goal(tmp_path / "nothere.png")
    junk = tmp_path / "junk.png"
    junk.write_text("not an image")
    with pytest.raises(GoalFileError, match=r"junk\.png: not an image"):
        load_goal(junk)
    png, side = save_goal(GoalImage(rgb, tmp_path / "goal.png", 1.0, "", _camera()))
    save_goal(GoalImage(np.zeros((480, 640, 3), np.uint8), tmp_path / "small.png"))
    (tmp_path / "small.yaml").write_text(side.read_text())  # a 960x540 camera for a 640x480 image
    with pytest.raises(GoalFileError, match=r"small\.png: the image is 640x480 but small\.yaml "
                                            r"describes a 960x540 camera"):
        load_goal(tmp_path / "small.png")
    side.write_text("camera_info: {image_width: 960}\ncamera_pose: {}\n")
    with pytest.raises(GoalFileError, match=r"goal\.yaml: not a goal description"):
        load_goal(png)
