"""The camera pose over TF, live between processes: a calibration (base -> camera_link) and a
camera driver (camera_link -> optical frame) publish on /tf_static from two writers, as on a real
cell; a node (`goal_image capture`, whose goal.yaml records the camera it used) joins them into
the pose it was given. A missing link is refused naming the frames."""

import subprocess
import time

import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from tf2_msgs.msg import TFMessage

from ocmpc_bringup.goal_file import load_goal
from ocmpc_bringup.process_graph import release_ros_domain, resolve_executable
from ocmpc_core import image_codec, qos, topics
from ocmpc_core.camera_model import T_LINK_OPTICAL, pose_matrix
from ocmpc_core.pose_messages import transform_stamped
from ocmpc_sim_bridge.push_cell import CellConfig

from ros_probe import Probe, isolated_test_env

pytestmark = pytest.mark.graph
OPTICAL = "kinect2_rgb_optical_frame"  # iai_kinect2's name, not the simulator's


def _capture(tmp_path, links: list[tuple[str, str, np.ndarray]], info_frame: str,
             *ros_args: str) -> tuple[subprocess.CompletedProcess, object]:
    """Run `goal_image capture` while a stand-in camera publishes frames and each of `links`
    comes from its own latched /tf_static writer."""
    env = isolated_test_env()
    probe = Probe(int(env["ROS_DOMAIN_ID"]))
    try:
        for parent, child, T in links:  # one broadcaster each, as separate tools would be
            pub = probe.node.create_publisher(TFMessage, topics.TF_STATIC, qos.TF_STATIC_QOS)
            pub.publish(TFMessage(transforms=[transform_stamped(
                parent, child, T, probe.node.get_clock().now().to_msg())]))
        camera = CellConfig().camera_model()
        pub_info = probe.node.create_publisher(CameraInfo, topics.COLOR_INFO, qos.SENSOR_QOS)
        pub_rgb = probe.node.create_publisher(Image, topics.COLOR_IMAGE, qos.SENSOR_QOS)
        rgb = np.full((camera.height, camera.width, 3), 90, np.uint8)

        def frame():
            header = Header(stamp=probe.node.get_clock().now().to_msg(), frame_id=info_frame)
            pub_info.publish(CameraInfo(header=header, **camera.camera_info_fields()))
            pub_rgb.publish(image_codec.encode(rgb, "rgb8", header))

        probe.node.create_timer(0.1, frame)
        exe = resolve_executable("ocmpc_bringup", "goal_image")
        args = [str(exe), "capture", "--out", str(tmp_path / "goal.png"), "--timeout", "8"]
        if ros_args:
            args += ["--ros-args", *ros_args]
        proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:
            probe.executor.spin_once(timeout_sec=0.05)
        if proc.poll() is None:
            proc.kill()
        out, err = proc.communicate()
        return subprocess.CompletedProcess(args, proc.returncode, out, err), camera
    finally:
        probe.close()
        release_ros_domain(int(env["ROS_DOMAIN_ID"]))


def _calibration(camera) -> np.ndarray:
    """base -> camera_link of the simulated camera, moved 4 mm and turned 1 degree about z, so
    the pose under test is not the one every other test uses."""
    half = np.radians(1.0) / 2
    turn = pose_matrix([0.004, -0.002, 0.0], [0.0, 0.0, np.sin(half), np.cos(half)])
    return turn @ camera.T_base_camera @ np.linalg.inv(T_LINK_OPTICAL)


def test_the_camera_pose_is_the_calibration_joined_with_the_driver_frame(tmp_path):
    camera = CellConfig().camera_model()
    T_base_link = _calibration(camera)
    run, _ = _capture(tmp_path, [("base", "camera_link", T_base_link),
                                 ("camera_link", OPTICAL, T_LINK_OPTICAL)], OPTICAL)
    assert run.returncode == 0, run.stdout + run.stderr
    saved = load_goal(tmp_path / "goal.png")
    np.testing.assert_allclose(saved.camera.T_base_camera, T_base_link @ T_LINK_OPTICAL,
                               atol=1e-9)
    assert saved.frame_id == OPTICAL


def test_camera_frame_names_the_frame_when_the_camera_info_does_not(tmp_path):
    camera = CellConfig().camera_model()
    T_base_link = _calibration(camera)
    run, _ = _capture(tmp_path, [("base", "camera_link", T_base_link),
                                 ("camera_link", OPTICAL, T_LINK_OPTICAL)], "",
                      "-p", f"camera_frame:={OPTICAL}")
    assert run.returncode == 0, run.stdout + run.stderr
    np.testing.assert_allclose(load_goal(tmp_path / "goal.png").camera.T_base_camera,
                               T_base_link @ T_LINK_OPTICAL, atol=1e-9)


def test_without_the_calibration_nothing_is_saved_and_the_frames_are_named(tmp_path):
    run, _ = _capture(tmp_path, [("camera_link", OPTICAL, T_LINK_OPTICAL)], OPTICAL)
    assert run.returncode == 1, run.stdout + run.stderr
    assert f"base -> {OPTICAL} on {topics.TF_STATIC}" in run.stderr, run.stderr
    assert "no static transform names frame 'base'" in run.stderr, run.stderr
    assert not (tmp_path / "goal.png").exists()
