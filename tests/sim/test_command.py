"""``bridge-inspect sim record`` writes a valid TUM folder; ``sim view`` writes a PNG."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from executive.cli import main
from executive.io.tum import iter_frames, list_folder, read_camera_yaml, read_trajectory


def test_record_writes_tum_folder(tmp_path) -> None:
    out = tmp_path / "seq"
    rc = main(
        [
            "sim",
            "record",
            "--world",
            "viaduct_2",
            "--out",
            str(out),
            "--frames",
            "6",
            "--width",
            "64",
            "--height",
            "48",
        ]
    )
    assert rc == 0
    K = read_camera_yaml(out)
    assert K is not None and (K.width, K.height) == (64, 48) and K.depth_scale == 5000.0
    entries = list_folder(out)
    assert len(entries) == 6 and all(e.label_path is not None for e in entries)
    frames = list(iter_frames(out))
    assert [round(f.t, 6) for f in frames] == [round(k / 30, 6) for k in range(6)]
    assert frames[0].gt_labels is not None and frames[0].gt_labels.max() <= 8
    assert np.any(frames[0].depth_m > 0)
    stamps, poses = read_trajectory(out / "groundtruth.txt")
    assert len(stamps) == 6
    np.testing.assert_allclose(poses[0][:3, 3], [-1.5 + 0.04, 0.0, 0.2], atol=1e-6)
    raw = cv2.imread(str(entries[0].depth_path), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16
    assert (
        "start_pose_world: [-1.500000, 0.000000, 0.000000]" in (out / "recording.yaml").read_text()
    )


def test_record_with_path_file(tmp_path) -> None:
    path = tmp_path / "p.txt"
    path.write_text("-1.0 0.0\n-1.0 0.0 90\n")
    out = tmp_path / "seq"
    assert (
        main(
            [
                "sim",
                "record",
                "--world",
                "viaduct_2",
                "--out",
                str(out),
                "--path",
                str(path),
                "--rate",
                "10",
                "--width",
                "32",
                "--height",
                "24",
            ]
        )
        == 0
    )
    stamps, poses = read_trajectory(out / "groundtruth.txt")
    np.testing.assert_allclose(np.diff(stamps), 0.1, atol=1e-6)  # --rate 10
    # ends facing +y (optical z along world +y), about 0.5 m further on
    np.testing.assert_allclose(poses[-1][:3, 2], [0, 1, 0], atol=0.05)
    assert poses[-1][0, 3] == pytest.approx(-1.0, abs=0.1)


def test_bad_world_is_one_line_exit_2(tmp_path, capsys) -> None:
    bad = tmp_path / "w.yaml"
    bad.write_text("name: x\nbridge: {deck: {length: 5, width: 5, soffit: 3}, colums: []}\n")
    assert main(["sim", "record", "--world", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "w.yaml:2: bridge.colums: unknown key" in err


def test_view_writes_png(tmp_path) -> None:
    out = tmp_path / "v.png"
    assert main(["sim", "view", "--world", "viaduct_2", "--out", str(out)]) == 0
    img = cv2.imread(str(out))
    assert img is not None and img.shape[1] >= 1280
