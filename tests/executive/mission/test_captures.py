"""The capture store: atomic, never-overwriting PNGs, fsynced JSON lines, resume, full disk; and
the atomic writers of ``executive.io.atomic`` it and every run-folder file use."""

from __future__ import annotations

import errno
import json
import os
import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest

from executive.io import atomic
from executive.io.atomic import (
    AppendLog,
    StorageError,
    repair_tail,
    save_npy_atomic,
    write_text_atomic,
)
from executive.mission import captures as cap_mod
from executive.mission.captures import (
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


# --- the atomic writers (executive.io.atomic) and what resume repairs --------------------------------
def disk_full_after(monkeypatch: pytest.MonkeyPatch, n_bytes: int) -> list[int]:
    """Every write gets ``n_bytes`` more through, then ENOSPC (a full disk); returns a list that
    records the refusals."""
    real = atomic._write_all
    left = {"n": n_bytes}
    refused: list[int] = []

    def write_all(fd: int, data) -> None:
        data = bytes(data)
        if len(data) <= left["n"]:
            left["n"] -= len(data)
            return real(fd, data)
        real(fd, data[: left["n"]])
        left["n"] = 0
        refused.append(len(data))
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic, "_write_all", write_all)
    return refused


def test_a_full_disk_never_leaves_a_truncated_file_or_a_temporary_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pts = tmp_path / "map_points.npy"
    save_npy_atomic(pts, np.ones((1000, 3), np.float32))
    refused = disk_full_after(monkeypatch, 5000)  # 12 kB do not fit
    with pytest.raises(StorageError) as exc:
        save_npy_atomic(pts, np.zeros((1000, 3), np.float32))
    assert refused == [12128]
    assert exc.value.errno == errno.ENOSPC and exc.value.filename == str(pts)
    assert str(exc.value) == f"cannot write {pts}: No space left on device (ENOSPC)"
    np.testing.assert_array_equal(np.load(pts), np.ones((1000, 3), np.float32))  # the old one
    with pytest.raises(StorageError):
        write_text_atomic(tmp_path / "new.txt", "x" * 10)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map_points.npy"]


def test_storage_errors_survive_the_trip_to_an_eval_worker_and_back() -> None:
    err = StorageError(errno.EROFS, "Read-only file system", "/x/summary.json")
    back = pickle.loads(pickle.dumps(err))
    assert isinstance(back, StorageError) and str(back) == str(err)
    assert str(err) == "cannot write /x/summary.json: Read-only file system (EROFS)"


def test_a_log_line_that_fails_half_way_is_taken_back(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = AppendLog(tmp_path / "ticks.jsonl")
    log.append('{"tick":1}')
    disk_full_after(monkeypatch, 4)
    with pytest.raises(StorageError, match="cannot append to .*ticks.jsonl: No space left"):
        log.append('{"tick":2,"t":0.2}')
    log.close()
    assert (tmp_path / "ticks.jsonl").read_text() == '{"tick":1}\n'


def test_repair_tail_cuts_only_a_partial_last_line(tmp_path: Path) -> None:
    p = tmp_path / "ticks.jsonl"
    p.write_bytes(b'{"a":1}\n{"a":2}\n')
    assert repair_tail(p) == 0 and p.read_bytes() == b'{"a":1}\n{"a":2}\n'
    p.write_bytes(b'{"a":1}\n{"a":2}\n{"a"')
    assert repair_tail(p) == 4 and p.read_bytes() == b'{"a":1}\n{"a":2}\n'
    p.write_bytes(b'{"a"')  # torn first line: nothing whole is left
    assert repair_tail(p) == 4 and p.read_bytes() == b""
    assert repair_tail(tmp_path / "absent.jsonl") == 0


def test_resume_moves_orphan_images_aside_removes_tmp_and_keeps_recorded_images(
    tmp_path: Path,
) -> None:
    store = CaptureStore(tmp_path)
    kept = [store.save(rgb(i), {"column": 2, "face": 0}).image for i in range(2)]
    store.close()
    recorded = {rel: (tmp_path / rel).read_bytes() for rel in kept}
    # a kill after the image landed but before its line did; another mid-image; one mid-line
    orphan = tmp_path / "images/C02/f0_002.png"
    orphan.write_bytes((tmp_path / kept[0]).read_bytes())
    (tmp_path / "images/C02/.f0_003.png.tmp999").write_bytes(b"\x89PNG")
    (tmp_path / "images/C02/.f0_004.png.tmp").write_bytes(b"\x89PNG")  # older writers' name
    with open(tmp_path / "captures.jsonl", "a") as f:
        f.write('{"image":"images/C02/f0_0')
    again = CaptureStore(tmp_path, resume=True)
    assert again.repairs == {"captures_cut_bytes": 25, "orphan_images": 1, "tmp_files": 2}
    assert (tmp_path / "orphans/images/C02/f0_002.png").read_bytes() == orphan.with_name(
        "f0_000.png"
    ).read_bytes()
    assert sorted(p.name for p in (tmp_path / "images/C02").iterdir()) == [
        "f0_000.png",
        "f0_001.png",
    ]
    assert all((tmp_path / rel).read_bytes() == data for rel, data in recorded.items())
    r = again.save(rgb(9), {"column": 2, "face": 0})
    again.close()
    assert r.image == "images/C02/f0_002.png"  # the name is free again
    assert len(read_captures(tmp_path / "captures.jsonl")) == 3
    # a second orphan of the same name does not overwrite the first one moved aside
    (tmp_path / "images/C02/f0_005.png").write_bytes(b"x")
    (tmp_path / "orphans/images/C02/f0_005.png").write_bytes(b"y")
    assert CaptureStore(tmp_path, resume=True).repairs["orphan_images"] == 1
    assert (tmp_path / "orphans/images/C02/f0_005.1.png").read_bytes() == b"x"


def test_a_record_that_cannot_be_appended_takes_its_image_back(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    store = CaptureStore(tmp_path)
    store.save(rgb(1), {"column": 0, "face": 0})
    real = atomic._write_all

    def log_full(fd: int, data) -> None:
        if os.readlink(f"/proc/self/fd/{fd}").endswith("captures.jsonl"):
            raise OSError(errno.ENOSPC, "No space left on device")
        real(fd, data)

    monkeypatch.setattr(atomic, "_write_all", log_full)
    with pytest.raises(StorageError, match="cannot append to .*captures.jsonl"):
        store.save(rgb(2), {"column": 0, "face": 0})
    store.close()
    assert sorted(p.name for p in (tmp_path / "images/C00").iterdir()) == ["f0_000.png"]
    assert len(read_captures(tmp_path / "captures.jsonl")) == 1


def test_the_one_writer_is_shared() -> None:
    from executive.io import tum
    from executive.report import page as report

    assert tum.write_text_atomic is atomic.write_text_atomic
    assert report.write_text_atomic is atomic.write_text_atomic
    assert cap_mod.write_json_atomic is atomic.write_json_atomic
    assert CaptureStoreError is StorageError
