"""The capture store: atomic, never-overwriting PNGs, fsynced JSON lines, resume, full disk."""

from __future__ import annotations

import errno
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from executive import captures as cap_mod
from executive.captures import (
    CaptureStore,
    CaptureStoreError,
    read_captures,
    write_bytes_exclusive,
    write_json_atomic,
)


def rgb(value: int) -> np.ndarray:
    img = np.zeros((8, 10, 3), np.uint8)
    img[..., 0] = value  # red channel: checks the RGB -> BGR conversion on disk
    return img


def test_images_and_lines_follow_the_design_layout(tmp_path: Path) -> None:
    store = CaptureStore(tmp_path)
    r1 = store.save(
        rgb(200),
        {"column": 3, "face": 1, "t": 1.5, "pose": [0, 0, 0], "quality": {"x": float("nan")}},
    )
    r2 = store.save(rgb(100), {"column": 3, "face": 1, "t": 2.0})
    store.close()
    assert (r1.image, r2.image) == ("images/C03/f1_000.png", "images/C03/f1_001.png")
    bgr = cv2.imread(str(tmp_path / r1.image))
    assert bgr[0, 0].tolist() == [0, 0, 200]
    lines = (tmp_path / "captures.jsonl").read_text().splitlines()
    assert [json.loads(x)["image"] for x in lines] == [r1.image, r2.image]
    assert json.loads(lines[0])["quality"] == {"x": None}
    assert not list(tmp_path.rglob(".*tmp*"))


def test_existing_images_are_never_overwritten(tmp_path: Path) -> None:
    (tmp_path / "images" / "C00").mkdir(parents=True)
    (tmp_path / "images" / "C00" / "f0_000.png").write_bytes(b"old")
    store = CaptureStore(tmp_path)
    r = store.save(rgb(1), {"column": 0, "face": 0})
    assert r.image == "images/C00/f0_001.png"
    assert (tmp_path / "images/C00/f0_000.png").read_bytes() == b"old"
    with pytest.raises(FileExistsError):
        write_bytes_exclusive(tmp_path / "images/C00/f0_000.png", b"new")


def test_a_second_run_into_a_used_folder_needs_resume(tmp_path: Path) -> None:
    CaptureStore(tmp_path).save(rgb(1), {"column": 0, "face": 0})
    with pytest.raises(FileExistsError, match="--resume"):
        CaptureStore(tmp_path)
    with pytest.raises(FileNotFoundError, match="no such mission folder"):
        CaptureStore(tmp_path / "nope", resume=True)


def test_resume_skips_torn_line_and_reports_done_faces(tmp_path: Path) -> None:
    store = CaptureStore(tmp_path)
    for i in range(3):
        store.save(rgb(i), {"column": 1, "face": 2, "goal": [1.5, 0.0, 0.0]})
    store.save(rgb(9), {"column": 1, "face": 3, "goal": [3.0, -1.5, 1.57]})
    store.close()
    with open(tmp_path / "captures.jsonl", "a") as f:
        f.write('{"image": "images/C01/f3_00')  # killed mid-write
    again = CaptureStore(tmp_path, resume=True)
    assert [d["face"] for d in again.done_faces(3)] == [2]
    assert again.done_faces(3)[0]["goal"] == [1.5, 0.0, 0.0]
    r = again.save(rgb(5), {"column": 1, "face": 3})
    again.close()
    assert r.image == "images/C01/f3_001.png"
    assert len(read_captures(tmp_path / "captures.jsonl")) == 5
    assert (tmp_path / "captures.jsonl").read_text().endswith("\n")


def test_full_disk_stops_with_a_clear_error_and_nothing_half_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    store = CaptureStore(tmp_path)
    store.save(rgb(1), {"column": 0, "face": 0})

    def full(path: Path, data: bytes) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(cap_mod, "write_bytes_exclusive", full)
    with pytest.raises(CaptureStoreError) as exc:
        store.save(rgb(2), {"column": 0, "face": 0})
    assert exc.value.errno == errno.ENOSPC and "No space left" in str(exc.value)
    store.close()
    assert len(read_captures(tmp_path / "captures.jsonl")) == 1
    assert sorted(p.name for p in (tmp_path / "images/C00").iterdir()) == ["f0_000.png"]


def test_write_json_atomic_replaces_whole_files(tmp_path: Path) -> None:
    p = tmp_path / "summary.json"
    write_json_atomic(p, {"a": np.float32(1.5), "b": np.arange(2), "c": float("inf")})
    assert json.loads(p.read_text()) == {"a": 1.5, "b": [0, 1], "c": None}
