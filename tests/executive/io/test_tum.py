"""executive.io.tum: camera.yaml and ground-truth files that must be refused with one line, and
TUM's association rule."""

import numpy as np
import pytest

from core.camera import CameraIntrinsics
from executive.io import tum

GOOD = "fx: 517.3\nfy: 516.5\ncx: 318.6\ncy: 255.3\nwidth: 640\nheight: 480\n"


def _yaml(tmp_path, text: str):
    (tmp_path / "camera.yaml").write_text(text)
    return tmp_path


def test_camera_yaml_with_distortion_as_a_list_or_as_keys(tmp_path):
    K = tum.read_camera_yaml(
        _yaml(tmp_path, GOOD + "distortion: [0.26, -0.95, -0.005, 0.003, 1.16]\n")
    )
    assert K is not None and K.distortion == (0.26, -0.95, -0.005, 0.003, 1.16)
    assert K.depth_scale == 5000.0 and (K.width, K.height) == (640, 480)
    K = tum.read_camera_yaml(_yaml(tmp_path, GOOD + "k1: 0.1\np2: 0.002\n"))
    assert K is not None and K.distortion == (0.1, 0.0, 0.0, 0.002, 0.0)
    K = tum.read_camera_yaml(_yaml(tmp_path, GOOD))
    assert K is not None and not K.distorted


def test_camera_yaml_round_trip_keeps_the_distortion(tmp_path):
    K = CameraIntrinsics(
        500.0, 501.0, 319.5, 239.5, 640, 480, 1000.0, (0.1, -0.2, 0.0, 0.001, 0.05)
    )
    tum.write_camera_yaml(tmp_path, K)
    assert tum.read_camera_yaml(tmp_path) == K
    tum.write_camera_yaml(tmp_path, K.pinhole())
    assert "distortion" not in (tmp_path / "camera.yaml").read_text()


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("- 517.3\n- 516.5\n", "expected a mapping"),
        ("just a string\n", "expected a mapping"),
        ("", "an empty file"),
        ("fx: 517.3\nfy: 516.5\n", "missing key(s) cx, cy, width, height"),
        (GOOD.replace("fx: 517.3", "fx: .nan"), "fx: expected a finite number > 0, got nan"),
        (GOOD.replace("fy: 516.5", "fy: -1"), "fy: expected a finite number > 0"),
        (GOOD.replace("cx: 318.6", "cx: .inf"), "cx: expected a finite number"),
        (GOOD.replace("cy: 255.3", "cy: centre"), "cy: expected a finite number, got 'centre'"),
        (GOOD.replace("width: 640", "width: 0"), "width: expected a whole number of pixels > 0"),
        (GOOD.replace("height: 480", "height: -480"), "height: expected a whole number"),
        (GOOD.replace("width: 640", "width: 640.5"), "width: expected a whole number"),
        (GOOD.replace("width: 640", "width: true"), "width: expected a whole number"),
        (GOOD + "depth_scale: 0\n", "depth_scale: expected a finite number > 0"),
        (GOOD + "distortion: [0.1, 0.2]\n", "distortion: expected a list [k1, k2, p1, p2, k3]"),
        (GOOD + "distortion: [0.1, .nan, 0, 0, 0]\n", "distortion[1]: expected a finite number"),
        (GOOD + "k1: fish\n", "k1: expected a finite number"),
        ("fx: [1, 2\n", "not valid YAML"),
    ],
)
def test_bad_camera_yaml_is_one_line_naming_the_file_and_key(tmp_path, text, needle):
    with pytest.raises(tum.DatasetError) as err:
        tum.read_camera_yaml(_yaml(tmp_path, text))
    msg = str(err.value)
    assert needle in msg and str(tmp_path / "camera.yaml") in msg and "\n" not in msg, msg


@pytest.mark.parametrize(
    ("line", "needle"),
    [
        ("1.0 0 0 0 0 0 0", "expected 'timestamp tx ty tz qx qy qz qw'"),
        ("1.0 0 0 zero 0 0 0 1", "not a number"),
        ("1.0 0 0 nan 0 0 0 1", "not a finite number"),
        ("1.0 0 0 0 0 0 0 0", "quaternion qx qy qz qw is zero"),
    ],
)
def test_bad_trajectory_line_names_file_and_line(tmp_path, line, needle):
    path = tmp_path / "groundtruth.txt"
    path.write_text(f"# header\n0.0 0 0 0 0 0 0 1\n{line}\n")
    with pytest.raises(tum.DatasetError, match=needle) as err:
        tum.read_trajectory(path)
    assert f"{path}:3:" in str(err.value)


def test_association_is_tums_closest_pairs_first():
    """Colour at 0.000 and 0.010, depth at 0.004 and 0.020: each colour frame taking its nearest
    depth frame gives one pair (both want 0.004); TUM's rule, closest pairs first, gives two."""
    rgb = [(0.000, "a"), (0.010, "b")]
    depth = [(0.004, "x"), (0.020, "y")]
    assert tum.associate(rgb, depth, 0.02) == [(0, 0), (1, 1)]
    # a far entry stays unpaired; each entry is used once
    assert tum.associate([(0.0, "a"), (1.0, "b")], [(0.005, "x")], 0.02) == [(0, 0)]
    assert tum.associate([], depth) == []


def test_frames_carry_the_depth_timestamp(tmp_path):
    from perception.slam.testing import T_world_cam_at, render

    K = CameraIntrinsics.from_hfov(64, 48, np.deg2rad(60.0))
    with tum.TumWriter(tmp_path, K, with_labels=False) as w:
        w.write(render(T_world_cam_at(-2.0, 0.0, 0.0), K, 1.0))
    (tmp_path / "depth.txt").write_text("0.985 depth/1.000000.png\n")
    frame = next(tum.iter_frames(tmp_path))
    assert frame.t == 1.0 and frame.depth_t == 0.985
