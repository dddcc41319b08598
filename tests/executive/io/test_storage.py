"""A run folder under a full disk, a read-only output folder, a crashing behaviour and a kill:
exit codes 3 / 4, one line on stderr, the robot stopped and closed, a summary written, nothing
half-written, and a resume that repairs what a kill left and keeps the earlier segments.

Missions run through ``bridge-inspect run`` with the fakes of ``behaviors.testing`` in place of
the simulator and the perception stack (``executive.mission.runner.make_robot`` / ``make_world_model``).
The full disk is a stand-in for the file system under ``executive.io.atomic._write_all``, through
which every byte of the run folder goes.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from behaviors.testing import FakeColumn, FakeRobot, ScriptedSlam, make_world
from executive import cli
from executive.io import atomic
from executive.io.atomic import TMP_RE
from executive.mission import runner
from executive.mission.run_folder import RESERVE_BYTES, RESERVE_NAME
from robots.port import Pose2D

REPO = Path(__file__).resolve().parents[3]
COLUMNS = [(1, (3.0, 0.0), 120), (2, (3.0, 4.0), 60)]
MAP_POINTS = 20000
"""Map size of the fake SLAM: 240 kB of float32, more than the full disk has left."""


class MappingSlam(ScriptedSlam):
    """ScriptedSlam with a map and a trajectory, so the final outputs are files of some size."""

    def map_points(self) -> tuple[np.ndarray, np.ndarray]:
        xyz = np.arange(MAP_POINTS * 3, dtype=np.float64).reshape(-1, 3) / 1000.0
        return np.arange(MAP_POINTS, dtype=np.int64), xyz

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        stamps = np.arange(self.calls, dtype=float) * 0.1
        poses = np.tile(np.eye(4), (len(stamps), 1, 1))
        poses[:, 0, 3] = stamps * 0.05
        return stamps, poses


class Fakes:
    """Puts fake robots and world models behind ``bridge-inspect run``; remembers the robots."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, robot_cls: type = FakeRobot, **kw) -> None:
        self.robots: list[FakeRobot] = []
        self.robot_cls, self.kw = robot_cls, kw
        monkeypatch.setattr(runner, "make_robot", self.make_robot)
        monkeypatch.setattr(runner, "make_world_model", self.make_world_model)

    def make_robot(self, cfg):
        robot = self.robot_cls(pose=Pose2D(0.0, 0.0, 0.0), **self.kw)
        self.robots.append(robot)
        return robot, None

    @staticmethod
    def make_world_model(cfg, robot):
        wm = make_world(
            columns=[FakeColumn(i, xy, n_points=n) for i, xy, n in COLUMNS], robot=robot
        )
        wm.use(slam=MappingSlam(robot))
        return wm


class KillingRobot(FakeRobot):
    """Sends itself ``sig`` once its clock passes ``at_s`` (Ctrl-C, or a kill -9)."""

    at_s = 30.0
    sig = signal.SIGINT

    def step(self, dt_s: float) -> None:
        super().step(dt_s)
        if self.t >= self.at_s and not getattr(self, "_sent", False):
            self._sent = True
            os.kill(os.getpid(), self.sig)


class FakeDisk:
    """A file system of ``capacity`` bytes under ``root`` (the bytes of the files there): a write
    that does not fit is written up to the limit and then fails with ENOSPC, as a full disk does.
    ``only`` limits the failures to files whose name contains it."""

    def __init__(self, root: Path, capacity: int, only: str | None = None) -> None:
        self.root, self.capacity, self.only = str(root), capacity, only
        self.refused: list[str] = []
        self._real = atomic._write_all

    def used(self) -> int:
        return sum(
            os.path.getsize(os.path.join(d, f)) for d, _, files in os.walk(self.root) for f in files
        )

    def write_all(self, fd: int, data) -> None:
        path = os.readlink(f"/proc/self/fd/{fd}")
        if not path.startswith(self.root) or (self.only and self.only not in path):
            return self._real(fd, data)
        data = bytes(data)
        free = max(0, self.capacity - self.used()) if self.only is None else 0
        if len(data) <= free:
            return self._real(fd, data)
        if free:
            self._real(fd, data[:free])
        self.refused.append(path)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def run_cli(*args: str) -> int:
    return cli.main(["run", "--quiet", *args])


def assert_folder_consistent(out: Path) -> None:
    """Nothing half-written: every JSON file and line parses, every image decodes and has its
    record, the map points load whole, no temporary file is left."""
    assert not [p for p in out.rglob(".*") if TMP_RE.match(p.name)]
    for p in out.rglob("*.json"):
        json.loads(p.read_text())
    for name in ("captures.jsonl", "ticks.jsonl"):
        if (out / name).exists():
            text = (out / name).read_text()
            assert text == "" or text.endswith("\n"), name
            for line in text.splitlines():
                json.loads(line)
    records = [json.loads(x) for x in (out / "captures.jsonl").read_text().splitlines()]
    on_disk = {str(p.relative_to(out)) for p in (out / "images").rglob("*.png")}
    assert on_disk == {r["image"] for r in records}
    for rel in on_disk:
        assert cv2.imread(str(out / rel)) is not None, rel
    for p in out.rglob("map_points.npy"):
        assert np.load(p).shape == (MAP_POINTS, 3)


def one_line(err: str) -> str:
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1, lines
    return lines[0]


# --- full disk ------------------------------------------------------------------------------------
def test_disk_full_mid_mission_ends_with_exit_3_a_summary_and_no_torn_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "run"
    fakes = Fakes(monkeypatch)
    disk = FakeDisk(out, capacity=RESERVE_BYTES + 60_000)  # the reserve and ~5 images
    monkeypatch.setattr(atomic, "_write_all", disk.write_all)
    assert run_cli("--out", str(out)) == 3
    line = one_line(capsys.readouterr().err)
    assert line.startswith("bridge-inspect: storage error: cannot ")
    assert "No space left on device (ENOSPC)" in line and str(out) in line
    assert f"summary in {out / 'summary.json'}" in line
    robot = fakes.robots[0]
    assert robot.closed and robot.cmd == (0.0, 0.0)
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "storage_error" and runner.exit_code(s) == 3
    assert s["storage_error"]["errno"] == errno.ENOSPC and s["storage_error"]["code"] == "ENOSPC"
    assert s["storage_error"]["file"] in line
    assert 1 <= s["images"] < 24  # stopped by the disk, not done
    # the 240 kB of map points did not fit after the images: absent, not truncated
    assert "map_points.npy" in s["not_written"] and not (out / "map_points.npy").exists()
    assert not (out / RESERVE_NAME).exists()
    assert_folder_consistent(out)
    assert disk.refused  # the disk did refuse writes


def test_disk_full_at_the_map_points_makes_a_completed_mission_a_storage_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "run"
    fakes = Fakes(monkeypatch)
    disk = FakeDisk(out, capacity=0, only="map_points.npy")
    monkeypatch.setattr(atomic, "_write_all", disk.write_all)
    assert run_cli("--out", str(out)) == 3
    line = one_line(capsys.readouterr().err)
    assert f"cannot write {out / 'map_points.npy'}: No space left on device" in line
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "storage_error" and s["images"] == 24 and s["faces_captured"] == 8
    assert s["not_written"] == ["map_points.npy"]
    assert s["storage_error"]["file"] == "map_points.npy"
    assert not (out / "map_points.npy").exists()
    for name in ("map.json", "slam_trajectory.txt", "report.html", "captures.jsonl"):
        assert (out / name).is_file(), name
    assert fakes.robots[0].closed
    assert_folder_consistent(out)


def test_a_summary_that_does_not_fit_whole_is_written_minimal(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """When even the freed reserve does not take the full summary, a minimal one keeps
    DESIGN.md's keys and the reason."""
    out = tmp_path / "run"
    Fakes(monkeypatch)
    real = atomic._write_all
    refused = []

    def write_all(fd, data) -> None:  # the full summary (~10 kB) does not fit, 2 kB do
        path = os.readlink(f"/proc/self/fd/{fd}")
        if ".summary.json.tmp" in path and len(data) > 2000:
            refused.append(len(data))
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(fd, data)

    monkeypatch.setattr(atomic, "_write_all", write_all)
    assert run_cli("--out", str(out)) == 3
    s = json.loads((out / "summary.json").read_text())
    assert len(refused) == 1 and s["minimal"] is True
    assert s["outcome"] == "storage_error" and s["storage_error"]["file"] == "summary.json"
    for key in ("world", "tree", "seed", "standoff_m", "sim_time_s", "wall_time_s", "images"):
        assert key in s, key
    assert s["not_written"] == ["summary.json (full)"]


# --- unwritable output folder ---------------------------------------------------------------------
def _make_read_only(folder: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """chmod 0o555; where that does not stop writes (root), refuse them with EACCES instead."""
    folder.chmod(0o555)
    probe = folder / "probe"
    try:
        probe.write_bytes(b"")
    except PermissionError:
        return
    probe.unlink()
    inside = str(folder)
    real_open, real_mkdir = os.open, os.mkdir

    def refuse(path) -> None:
        if os.path.abspath(os.fspath(path)).startswith(inside):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), os.fspath(path))

    def fake_open(path, flags, *a, **kw):
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            refuse(path)
        return real_open(path, flags, *a, **kw)

    def fake_mkdir(path, *a, **kw):
        if not os.path.isdir(path):
            refuse(path)
        return real_mkdir(path, *a, **kw)

    monkeypatch.setattr(os, "open", fake_open)
    monkeypatch.setattr(os, "mkdir", fake_mkdir)


@pytest.mark.parametrize("where", ["the folder", "its parent"])
def test_read_only_out_is_one_line_and_exit_3_before_the_robot_starts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture, where: str
) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    out = ro if where == "the folder" else ro / "run"
    fakes = Fakes(monkeypatch)
    _make_read_only(ro, monkeypatch)
    try:
        assert run_cli("--out", str(out)) == 3
    finally:
        ro.chmod(0o755)
    line = one_line(capsys.readouterr().err)
    assert line.startswith(
        f"bridge-inspect: storage error: cannot {'write into' if out == ro else 'create'} {out}:"
    )
    assert "Permission denied (EACCES)" in line
    assert fakes.robots == []  # never started
    assert list(ro.iterdir()) == []  # nothing half-written


# --- other errors ---------------------------------------------------------------------------------
class Boom(Exception):
    pass


class CrashingRobot(FakeRobot):
    """A robot whose driver fails on the first command after 5 s."""

    def drive(self, v: float, w: float) -> None:
        if self.t > 5.0 and (v or w):
            raise Boom("motor controller went away")
        super().drive(v, w)


@pytest.mark.parametrize("debug", [False, True])
def test_an_exception_in_a_behaviour_ends_in_a_summary_exit_4_and_the_robot_closed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture, debug: bool
) -> None:
    out = tmp_path / "run"
    fakes = Fakes(monkeypatch, robot_cls=CrashingRobot)
    argv = ["--debug"] if debug else []
    assert cli.main([*argv, "run", "--quiet", "--out", str(out)]) == 4
    err = capsys.readouterr().err
    assert ("Traceback" in err) is debug
    line = err.splitlines()[-1] if debug else one_line(err)
    assert line.startswith("bridge-inspect: mission error: ")
    assert "Boom: motor controller went away" in line and "inspect_columns.xml:" in line
    robot = fakes.robots[0]
    assert robot.closed and robot.cmd == (0.0, 0.0)
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "error" and runner.exit_code(s) == 4
    assert "Boom: motor controller went away" in s["message"]
    assert s["sim_time_s"] == pytest.approx(5.1, abs=0.15)
    assert_folder_consistent(out)


def test_old_disk_full_summaries_still_read_as_exit_3() -> None:
    assert runner.exit_code({"outcome": "disk_full"}) == 3
    assert runner.exit_code({"outcome": "storage_error"}) == 3
    assert runner.exit_code({"outcome": "error"}) == 4


# --- resume ---------------------------------------------------------------------------------------
KILLED_RUN = """
import signal, sys
import pytest
sys.path.insert(0, {tests!r})
import test_storage as t
from executive import cli

class Kill9(t.KillingRobot):
    at_s = 25.0
    sig = signal.SIGKILL

t.Fakes(pytest.MonkeyPatch(), robot_cls=Kill9)
sys.exit(cli.main(["run", "--quiet", "--out", {out!r}]))
"""
"""A mission killed with SIGKILL at 25 s of robot time, in a process of its own."""


def test_resume_after_a_kill_repairs_ticks_moves_orphans_drops_tmp_and_counts_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "run"
    script = KILLED_RUN.format(tests=str(Path(__file__).resolve().parent), out=str(out))
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-c", script], cwd=REPO, env=env, timeout=300)
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "summary.json").exists()  # killed: no summary
    n_before = len((out / "captures.jsonl").read_text().splitlines())
    assert n_before >= 1
    # what a kill in the middle of writes leaves besides
    torn = b'{"tick":251,"t":25.1,"status":{"Mis'
    with open(out / "ticks.jsonl", "ab") as f:
        f.write(torn)
    last_whole = (out / "ticks.jsonl").read_bytes()[: -len(torn)].splitlines()[-1]
    orphan = out / "images" / "C01" / "f0_009.png"
    orphan.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(orphan), np.full((8, 8, 3), 77, np.uint8))
    orphan_bytes = orphan.read_bytes()
    (out / "images" / "C01" / f".f0_010.png.tmp{os.getpid() + 1}").write_bytes(b"\x89PNG half")
    (out / ".map.json.tmp4242").write_text('{"colu')
    kept = {
        r["image"]: (out / r["image"]).read_bytes()
        for r in map(json.loads, (out / "captures.jsonl").read_text().splitlines())
    }

    Fakes(monkeypatch)
    assert run_cli("--resume", str(out)) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "completed" and s["segment"] == 2
    assert s["resume_repairs"] == {
        "captures_cut_bytes": 0,
        "orphan_images": 1,
        "tmp_files": 2,
        "ticks_cut_bytes": len(torn),
    }
    assert (out / "orphans" / "images" / "C01" / "f0_009.png").read_bytes() == orphan_bytes
    for rel, data in kept.items():  # images with a record are never touched
        assert (out / rel).read_bytes() == data
    lines = (out / "ticks.jsonl").read_bytes().splitlines()
    i = lines.index(last_whole)
    marker = json.loads(lines[i + 1])
    assert marker == {"segment": 2, "t": 0.0, "resumed": True, "cut_bytes": len(torn)}
    assert len(lines) > i + 2 and "segment" not in json.loads(lines[i + 2])
    assert s["images"] == len((out / "captures.jsonl").read_text().splitlines()) >= n_before
    assert not (out / RESERVE_NAME).exists()
    assert_folder_consistent(out)


def test_resume_keeps_each_segments_summary_and_trajectories(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "run"
    Fakes(monkeypatch, robot_cls=KillingRobot)  # Ctrl-C at 30 s: summary, map, trajectories
    assert run_cli("--out", str(out)) == 130
    first = json.loads((out / "summary.json").read_text())
    first_traj = (out / "slam_trajectory.txt").read_text()
    assert first["outcome"] == "interrupted" and first["segment"] == 1

    Fakes(monkeypatch)
    assert run_cli("--resume", str(out)) == 0
    seg1 = out / "segments" / "1"
    assert json.loads((seg1 / "summary.json").read_text()) == first
    assert (seg1 / "slam_trajectory.txt").read_text() == first_traj
    archived = {p.name for p in seg1.iterdir()}
    assert {"summary.json", "map.json", "map_points.npy", "slam_trajectory.txt"} <= archived
    assert not archived & {"captures.jsonl", "ticks.jsonl", "config.yaml", "report.html"}
    second = json.loads((out / "summary.json").read_text())
    assert second["segment"] == 2 and second["outcome"] == "completed"
    assert second["previous_segments"] == [
        {
            "segment": 1,
            "outcome": "interrupted",
            "sim_time_s": first["sim_time_s"],
            "images": first["images"],
            "summary": "segments/1/summary.json",
        }
    ]
    assert second["images"] == first["images"] + second["images_this_segment"]
    assert (out / "slam_trajectory.txt").read_text() != first_traj  # its own
    # a third segment numbers on and keeps both
    Fakes(monkeypatch)
    assert run_cli("--resume", str(out)) == 0
    third = json.loads((out / "summary.json").read_text())
    assert third["segment"] == 3
    assert [p["segment"] for p in third["previous_segments"]] == [1, 2]
    markers = [
        json.loads(x) for x in (out / "ticks.jsonl").read_text().splitlines() if '"segment"' in x
    ]
    assert [m["segment"] for m in markers] == [2, 3]
    assert_folder_consistent(out)


def test_archive_moves_one_segments_outputs_and_finishes_a_move_a_kill_interrupted(
    tmp_path: Path,
) -> None:
    from executive.mission.run_folder import RunFolder

    shared = ("captures.jsonl", "ticks.jsonl", "config.yaml", "report.html")
    for name in (*shared, "map.json", "map_points.ply", "slam_trajectory.txt"):
        (tmp_path / name).write_text(name)
    (tmp_path / "summary.json").write_text('{"segment": 2, "outcome": "completed"}')
    (tmp_path / "segments" / "1").mkdir(parents=True)
    (tmp_path / "segments" / "1" / "summary.json").write_text('{"outcome": "interrupted"}')
    folder = RunFolder(tmp_path, created=False)
    assert folder.archive_segment() == {"segment": 2, "outcome": "completed"}
    assert sorted(os.listdir(tmp_path / "segments" / "2")) == [
        "map.json",
        "map_points.ply",
        "slam_trajectory.txt",
        "summary.json",
    ]
    assert all((tmp_path / name).read_text() == name for name in shared)  # stay for all
    # killed after the map moved, before the summary did: the next resume completes segment 3
    (tmp_path / "segments" / "3").mkdir()
    (tmp_path / "segments" / "3" / "map.json").write_text("{}")
    (tmp_path / "groundtruth.txt").write_text("gt")
    (tmp_path / "summary.json").write_text('{"segment": 3}')
    assert folder.archive_segment() == {"segment": 3}
    assert sorted(os.listdir(tmp_path / "segments" / "3")) == [
        "groundtruth.txt",
        "map.json",
        "summary.json",
    ]
    assert folder.archive_segment() is None  # nothing left to move
    assert [p["segment"] for p in folder.previous_segments()] == [1, 2, 3]
