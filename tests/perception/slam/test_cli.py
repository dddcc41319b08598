"""``bridge-inspect slam``: trajectory and stats on a rendered TUM folder, and bad input."""

import json
import shutil

import cv2
import numpy as np
import pytest

from core.camera import CameraIntrinsics
from executive.cli import main
from executive.io import tum
from perception.slam.metrics import ate
from perception.slam.testing import T_world_cam_at, render

K = CameraIntrinsics.from_hfov(320, 240, np.deg2rad(60.0))


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("seq") / "seq"
    with tum.TumWriter(out, K, with_labels=False) as w:
        for i in range(12):
            s = i / 15.0
            T = T_world_cam_at(-2.0 + 0.2 * s, 0.1 * s, 0.3 * s)
            w.write(render(T, K, 100.0 + s), T)
    return out


def test_writes_a_trajectory_in_the_ground_truth_frame_and_stats(folder, tmp_path):
    traj, stats_path = tmp_path / "traj.txt", tmp_path / "stats.json"
    rc = main(["slam", str(folder), "--out", str(traj), "--stats", str(stats_path)])
    assert rc == 0
    t, T = tum.read_trajectory(traj)
    gt_t, gt = tum.read_trajectory(folder / "groundtruth.txt")
    assert len(t) == 12
    np.testing.assert_allclose(T[0], gt[0], atol=1e-5)  # aligned to the first ground-truth pose
    assert ate(t, T, gt_t, gt, align=False).rmse < 0.01
    stats = json.loads(stats_path.read_text())
    assert stats["frames"] == 12 and stats["tracked_share"] == 1.0
    for key in ("ms_per_frame_median", "ms_per_frame_p95", "keyframes", "map_points", "skipped"):
        assert key in stats
    assert stats["ms_per_frame_median"] > 0 and stats["map_points"] > 100


def test_bad_frames_are_skipped_and_counted(folder, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(folder, bad)
    names = sorted(p.name for p in (bad / "rgb").iterdir())
    (bad / "rgb" / names[3]).write_bytes(b"not a png")  # unreadable
    cv2.imwrite(str(bad / "depth" / names[5]), np.zeros((240, 320), np.uint16))  # all-zero depth
    cv2.imwrite(str(bad / "depth" / names[7]), np.zeros((10, 10), np.uint16))  # size mismatch
    for kind in ("rgb", "depth"):  # a last entry whose timestamp goes back in time
        with open(bad / f"{kind}.txt", "a") as fh:
            fh.write(f"50.0 {kind}/{names[4]}\n")
    stats_path = tmp_path / "s.json"
    rc = main(["slam", str(bad), "--out", str(tmp_path / "t.txt"), "--stats", str(stats_path)])
    assert rc == 0
    stats = json.loads(stats_path.read_text())
    assert stats["skipped"] == {"unreadable": 2, "zero_depth": 1, "out_of_order": 1}
    assert stats["tracked"] == 9
    assert any(names[3] in e for e in stats["skipped_examples"])


def test_intrinsics_flag_replaces_a_missing_camera_yaml(folder, tmp_path, capsys):
    bare = tmp_path / "bare"
    shutil.copytree(folder, bare)
    (bare / "camera.yaml").unlink()
    out = tmp_path / "t.txt"
    assert main(["slam", str(bare), "--out", str(out)]) == 2
    assert "camera.yaml" in capsys.readouterr().err
    assert main(["slam", str(bare), "--out", str(out), "--intrinsics", "1,2,3"]) == 2
    assert "--intrinsics" in capsys.readouterr().err
    flag = f"{K.fx},{K.fy},{K.cx},{K.cy}"
    assert (
        main(["slam", str(bare), "--out", str(out), "--intrinsics", flag, "--max-frames", "4"]) == 0
    )
    assert len(tum.read_trajectory(out)[0]) == 4


def test_missing_folder_is_a_one_line_error(tmp_path, capsys):
    assert main(["slam", str(tmp_path / "nope"), "--out", str(tmp_path / "t.txt")]) == 2
    assert "nope" in capsys.readouterr().err


def test_a_malformed_ground_truth_line_keeps_the_trajectory(folder, tmp_path, capsys):
    bad = tmp_path / "badgt"
    shutil.copytree(folder, bad)
    with open(bad / "groundtruth.txt", "a") as fh:
        fh.write("101.0 0.1 0.2 oops 0 0 0 1\n")
    n_lines = len((bad / "groundtruth.txt").read_text().splitlines())
    traj, stats_path = tmp_path / "t.txt", tmp_path / "s.json"
    rc = main(["slam", str(bad), "--out", str(traj), "--stats", str(stats_path)])
    assert rc == 0
    t, T = tum.read_trajectory(traj)
    assert len(t) == 12
    np.testing.assert_allclose(T[0], np.eye(4), atol=1e-9)  # the map frame: no ground truth
    err = capsys.readouterr().err
    assert f"groundtruth.txt:{n_lines}: not a number" in err and len(err.strip().splitlines()) == 1
    stats = json.loads(stats_path.read_text())
    assert "ate_rmse_m" not in stats and f"groundtruth.txt:{n_lines}" in stats["ate_error"]


@pytest.mark.parametrize(
    ("text", "needle"),
    [("- 1\n- 2\n", "expected a mapping"), (None, "fx: expected a finite number > 0, got nan")],
)
def test_bad_camera_yaml_is_exit_2_and_one_line(folder, tmp_path, capsys, text, needle):
    bad = tmp_path / "badcam"
    shutil.copytree(folder, bad)
    cam = bad / "camera.yaml"
    cam.write_text(text if text is not None else cam.read_text().replace(f"fx: {K.fx}", "fx: .nan"))
    assert main(["slam", str(bad), "--out", str(tmp_path / "t.txt")]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "camera.yaml" in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "t.txt").exists()


def test_two_runs_of_the_same_folder_write_the_same_trajectory(folder, tmp_path):
    for name in ("a.txt", "b.txt"):
        assert main(["slam", str(folder), "--out", str(tmp_path / name)]) == 0
    assert (tmp_path / "a.txt").read_bytes() == (tmp_path / "b.txt").read_bytes()


def test_slam_parameters_from_set_and_sensor(folder, tmp_path, capsys):
    from executive.commands.slam import slam_params

    p = slam_params("kinect_v1", ["slam.ba_window=4"])
    assert p.rolling_shutter_s == 0.02 and p.ba_window == 4 and not p.ba_async
    assert slam_params("generic", [], async_ba=True).ba_async
    out = str(tmp_path / "t.txt")
    assert main(["slam", str(folder), "--out", out, "--set", "robot.width=3"]) == 2
    assert "slam.* keys only" in capsys.readouterr().err
    assert main(["slam", str(folder), "--out", out, "--set", "slam.ba_window=x"]) == 2
    assert "slam.ba_window" in capsys.readouterr().err


def test_frames_are_solved_again_on_the_final_map_unless_no_refine(folder, tmp_path):
    """By default every frame that is not a keyframe is solved again against the final map
    (``offline.refine_trajectory``): those rows move, the keyframes' rows do not; with
    ``--no-refine`` the poses are the tracked ones."""
    paths = {k: (tmp_path / f"{k}.txt", tmp_path / f"{k}.json") for k in ("on", "off")}
    for k, extra in (("on", []), ("off", ["--no-refine"])):
        traj, stats = paths[k]
        assert main(["slam", str(folder), "--out", str(traj), "--stats", str(stats), *extra]) == 0
    on, off = (json.loads(paths[k][1].read_text()) for k in ("on", "off"))
    assert off["refined"] == 0
    assert 0 < on["refined"] == on["tracked"] - on["keyframes"]
    (t_on, T_on), (t_off, T_off) = (tum.read_trajectory(paths[k][0]) for k in ("on", "off"))
    np.testing.assert_array_equal(t_on, t_off)
    moved = np.abs(T_on - T_off).max(axis=(1, 2)) > 1e-9
    assert moved.sum() == on["refined"]
    gt_t, gt = tum.read_trajectory(folder / "groundtruth.txt")
    assert ate(t_on, T_on, gt_t, gt, align=False).rmse < 0.01
