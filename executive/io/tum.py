"""The TUM RGB-D folder layout (DESIGN.md): reading, writing, trajectories.

``rgb/*.png``, ``depth/*.png`` (uint16, metres x depth_scale), ``rgb.txt`` and ``depth.txt``
(``timestamp path``), ``groundtruth.txt`` (``timestamp tx ty tz qx qy qz qw``), ``camera.yaml``
(``fx fy cx cy width height depth_scale``) and, in recorded sequences, ``labels/*.png``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from core.camera import CameraIntrinsics, RgbdFrame

# write_text_atomic is the one atomic text writer (temporary file, fsync, rename), re-exported
from executive.io.atomic import write_text_atomic  # noqa: F401


class DatasetError(ValueError):
    """A TUM folder that cannot be read; the message names the file."""


# ---------------------------------------------------------------------------------------------
# poses


def quat_to_rot(qx: float, qy: float, qz: float, qw: float) -> np.ndarray:
    """Unit quaternion (x, y, z, w) to a 3x3 rotation matrix."""
    q = np.array([qw, qx, qy, qz], dtype=np.float64)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rot_to_quat(R: np.ndarray) -> np.ndarray:
    """3x3 rotation to a unit quaternion (x, y, z, w) with w >= 0."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        w, x, y, z = (
            0.25 * s,
            (R[2, 1] - R[1, 2]) / s,
            (R[0, 2] - R[2, 0]) / s,
            (R[1, 0] - R[0, 1]) / s,
        )
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x, y, z = (
            (R[2, 1] - R[1, 2]) / s,
            0.25 * s,
            (R[0, 1] + R[1, 0]) / s,
            (R[0, 2] + R[2, 0]) / s,
        )
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x, y, z = (
            (R[0, 2] - R[2, 0]) / s,
            (R[0, 1] + R[1, 0]) / s,
            0.25 * s,
            (R[1, 2] + R[2, 1]) / s,
        )
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x, y, z = (
            (R[1, 0] - R[0, 1]) / s,
            (R[0, 2] + R[2, 0]) / s,
            (R[1, 2] + R[2, 1]) / s,
            0.25 * s,
        )
    q = np.array([x, y, z, w])
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def read_trajectory(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """A TUM trajectory file to timestamps (N,) and 4x4 poses (N, 4, 4)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: trajectory file not found")
    stamps, poses = [], []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(",", " ").split()
        if len(parts) != 8:
            raise DatasetError(f"{path}:{lineno}: expected 'timestamp tx ty tz qx qy qz qw'")
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise DatasetError(f"{path}:{lineno}: not a number") from None
        if not all(np.isfinite(vals)):
            raise DatasetError(f"{path}:{lineno}: not a finite number")
        if np.linalg.norm(vals[4:8]) < 1e-6:
            raise DatasetError(f"{path}:{lineno}: quaternion qx qy qz qw is zero")
        T = np.eye(4)
        T[:3, :3] = quat_to_rot(*vals[4:8])
        T[:3, 3] = vals[1:4]
        stamps.append(vals[0])
        poses.append(T)
    return np.asarray(stamps, dtype=np.float64), np.asarray(poses).reshape(-1, 4, 4)


def format_trajectory(stamps: np.ndarray, poses: np.ndarray) -> str:
    """Timestamps (N,) and poses (N, 4, 4) as TUM trajectory text."""
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for t, T in zip(stamps, poses):
        q = rot_to_quat(T[:3, :3])
        x, y, z = T[:3, 3]
        lines.append(f"{t:.6f} {x:.6f} {y:.6f} {z:.6f} {q[0]:.7f} {q[1]:.7f} {q[2]:.7f} {q[3]:.7f}")
    return "\n".join(lines) + "\n"


def write_trajectory(path: str | Path, stamps: np.ndarray, poses: np.ndarray) -> None:
    write_text_atomic(path, format_trajectory(stamps, poses))


# ---------------------------------------------------------------------------------------------
# reading a folder


@dataclass(frozen=True)
class TumEntry:
    """One associated rgb/depth pair of a TUM folder."""

    t: float
    rgb_path: Path
    depth_path: Path
    label_path: Path | None
    depth_t: float | None = None
    """Timestamp of the depth image (``depth.txt``); the colour image's is ``t``."""


def _read_list(path: Path) -> list[tuple[float, str]]:
    if not path.is_file():
        raise DatasetError(f"{path}: missing (a TUM folder needs rgb.txt and depth.txt)")
    out = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) < 2:
            raise DatasetError(f"{path}:{lineno}: expected 'timestamp filename'")
        try:
            out.append((float(parts[0]), parts[1]))
        except ValueError:
            raise DatasetError(f"{path}:{lineno}: timestamp {parts[0]!r} is not a number") from None
    return out


_CAMERA_KEYS = ("fx", "fy", "cx", "cy", "width", "height")
_DISTORTION_KEYS = ("k1", "k2", "p1", "p2", "k3")


def _finite(path: Path, key: str, value: object, positive: bool = False) -> float:
    """A number from camera.yaml, or DatasetError naming the file and the key."""
    want = "a finite number > 0" if positive else "a finite number"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DatasetError(f"{path}: {key}: expected {want}, got {value!r}")
    x = float(value)
    if not np.isfinite(x) or (positive and x <= 0):
        raise DatasetError(f"{path}: {key}: expected {want}, got {value!r}")
    return x


def _size(path: Path, key: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
        raise DatasetError(f"{path}: {key}: expected a whole number of pixels > 0, got {value!r}")
    if int(value) <= 0:
        raise DatasetError(f"{path}: {key}: expected a whole number of pixels > 0, got {value!r}")
    return int(value)


def _distortion(path: Path, data: dict) -> tuple[float, ...]:
    """``distortion: [k1, k2, p1, p2, k3]`` (or four, k3 = 0), or the keys ``k1`` ... ``k3``."""
    if "distortion" in data:
        d = data["distortion"]
        if not isinstance(d, list) or len(d) not in (4, 5):
            raise DatasetError(
                f"{path}: distortion: expected a list [k1, k2, p1, p2, k3], got {d!r}"
            )
        return tuple(_finite(path, f"distortion[{i}]", x) for i, x in enumerate(d))
    return tuple(_finite(path, k, data.get(k, 0.0)) for k in _DISTORTION_KEYS)


def read_camera_yaml(folder: str | Path) -> CameraIntrinsics | None:
    """``camera.yaml`` of a TUM folder, or None when absent.

    Keys: ``fx fy cx cy`` (pixels), ``width height``, optional ``depth_scale`` (raw units per
    metre, default 5000) and the plumb-bob distortion as ``distortion: [k1, k2, p1, p2, k3]`` or
    as separate ``k1`` ... ``k3`` keys (default: none). Anything else in the file is ignored.
    DatasetError names the file and the key that is missing or wrong.
    """
    path = Path(folder) / "camera.yaml"
    if not path.is_file():
        return None
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DatasetError(f"{path}: not valid YAML ({first})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetError(f"{path}: unreadable ({exc})") from None
    if not isinstance(data, dict):
        raise DatasetError(
            f"{path}: expected a mapping with keys {', '.join(_CAMERA_KEYS)}, "
            f"got {type(data).__name__ if data is not None else 'an empty file'}"
        )
    missing = [k for k in _CAMERA_KEYS if k not in data]
    if missing:
        raise DatasetError(f"{path}: missing key(s) {', '.join(missing)}")
    return CameraIntrinsics(
        _finite(path, "fx", data["fx"], positive=True),
        _finite(path, "fy", data["fy"], positive=True),
        _finite(path, "cx", data["cx"]),
        _finite(path, "cy", data["cy"]),
        _size(path, "width", data["width"]),
        _size(path, "height", data["height"]),
        _finite(path, "depth_scale", data.get("depth_scale", 5000.0), positive=True),
        _distortion(path, data),  # type: ignore[arg-type]
    )


def write_camera_yaml(folder: str | Path, K: CameraIntrinsics) -> None:
    fields: dict[str, object] = {
        "fx": K.fx,
        "fy": K.fy,
        "cx": K.cx,
        "cy": K.cy,
        "width": K.width,
        "height": K.height,
        "depth_scale": K.depth_scale,
    }
    if K.distorted:
        fields["distortion"] = list(K.distortion)
    text = yaml.safe_dump(fields, sort_keys=False, default_flow_style=None)
    write_text_atomic(Path(folder) / "camera.yaml", text)


def associate(
    a: list[tuple[float, str]], b: list[tuple[float, str]], max_dt_s: float = 0.02
) -> list[tuple[int, int]]:
    """TUM's ``associate.py``: of all pairs within ``max_dt_s``, the closest first, each entry
    used once; index pairs (into ``a``, into ``b``) in ``a``'s order.

    (Each colour frame taking only its nearest depth frame loses a frame wherever two colour
    frames share a nearest one: 55 of the 61 pairs of 70 fr1/rpy frames.)"""
    if not a or not b:
        return []
    ta = np.array([t for t, _ in a])
    tb = np.array([t for t, _ in b])
    order_b = np.argsort(tb, kind="stable")
    tbs = tb[order_b]
    lo = np.searchsorted(tbs, ta - max_dt_s, side="left")
    hi = np.searchsorted(tbs, ta + max_dt_s, side="right")
    cand = [
        (abs(float(tbs[k]) - float(ta[i])), i, int(order_b[k]))
        for i in range(len(a))
        for k in range(lo[i], hi[i])
        if abs(tbs[k] - ta[i]) <= max_dt_s
    ]
    cand.sort()
    used_a: set[int] = set()
    used_b: set[int] = set()
    pairs = []
    for _, i, j in cand:
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            pairs.append((i, j))
    return sorted(pairs)


def list_folder(folder: str | Path, max_dt_s: float = 0.02) -> list[TumEntry]:
    """Associated entries of a TUM folder, in rgb.txt order. Raises DatasetError with the file."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: not a folder")
    rgb = _read_list(folder / "rgb.txt")
    depth = _read_list(folder / "depth.txt")
    labels_dir = folder / "labels"
    entries = []
    for i, j in associate(rgb, depth, max_dt_s):
        rgb_rel = rgb[i][1]
        label = labels_dir / Path(rgb_rel).name
        entries.append(
            TumEntry(
                rgb[i][0],
                folder / rgb_rel,
                folder / depth[j][1],
                label if label.is_file() else None,
                depth[j][0],
            )
        )
    if not entries:
        raise DatasetError(f"{folder}: no rgb/depth pairs within {max_dt_s} s of each other")
    return entries


def read_frame(entry: TumEntry, K: CameraIntrinsics) -> RgbdFrame:
    """Load one entry. Raises DatasetError naming the file that is missing, unreadable or mis-sized."""
    bgr = cv2.imread(str(entry.rgb_path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DatasetError(f"{entry.rgb_path}: missing or not an image")
    depth_raw = cv2.imread(str(entry.depth_path), cv2.IMREAD_UNCHANGED)
    if depth_raw is None:
        raise DatasetError(f"{entry.depth_path}: missing or not an image")
    if depth_raw.ndim != 2:
        raise DatasetError(f"{entry.depth_path}: depth must be a single-channel image")
    if bgr.shape[:2] != depth_raw.shape[:2]:
        raise DatasetError(
            f"{entry.depth_path}: size {depth_raw.shape[1]}x{depth_raw.shape[0]} differs from "
            f"{entry.rgb_path.name} ({bgr.shape[1]}x{bgr.shape[0]})"
        )
    if (bgr.shape[1], bgr.shape[0]) != (K.width, K.height):
        raise DatasetError(
            f"{entry.rgb_path}: size {bgr.shape[1]}x{bgr.shape[0]} differs from the camera's "
            f"{K.width}x{K.height}"
        )
    labels = None
    if entry.label_path is not None:
        labels = cv2.imread(str(entry.label_path), cv2.IMREAD_UNCHANGED)
        if labels is None or labels.shape[:2] != bgr.shape[:2]:
            raise DatasetError(f"{entry.label_path}: unreadable or size differs from the rgb image")
    depth_m = depth_raw.astype(np.float32) / np.float32(K.depth_scale)
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    return RgbdFrame(entry.t, rgb, depth_m, K, labels, entry.depth_t)


def iter_frames(folder: str | Path, K: CameraIntrinsics | None = None) -> Iterator[RgbdFrame]:
    """Frames of a TUM folder in order (intrinsics from camera.yaml unless given)."""
    K = K or read_camera_yaml(folder)
    if K is None:
        raise DatasetError(
            f"{Path(folder) / 'camera.yaml'}: missing; pass the intrinsics explicitly"
        )
    for entry in list_folder(folder):
        yield read_frame(entry, K)


# ---------------------------------------------------------------------------------------------
# writing a folder


class TumWriter:
    """Writes a TUM folder frame by frame; every file lands atomically, lists are appended."""

    def __init__(self, folder: str | Path, K: CameraIntrinsics, with_labels: bool = True) -> None:
        self.folder = Path(folder)
        self.K = K
        for sub in ("rgb", "depth") + (("labels",) if with_labels else ()):
            (self.folder / sub).mkdir(parents=True, exist_ok=True)
        write_camera_yaml(self.folder, K)
        self._rgb = open(self.folder / "rgb.txt", "w")
        self._depth = open(self.folder / "depth.txt", "w")
        self._gt = open(self.folder / "groundtruth.txt", "w")
        for fh, what in ((self._rgb, "rgb"), (self._depth, "depth")):
            fh.write(f"# {what} images\n# timestamp filename\n")
        self._gt.write(
            "# ground truth camera optical frame in world\n# timestamp tx ty tz qx qy qz qw\n"
        )
        self.count = 0

    @staticmethod
    def _imwrite(path: Path, img: np.ndarray) -> None:
        tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
        if not cv2.imwrite(str(tmp), img):
            raise OSError(f"{path}: could not write image")
        os.replace(tmp, path)

    def write(self, frame: RgbdFrame, T_world_cam: np.ndarray | None = None) -> None:
        name = f"{frame.t:.6f}.png"
        self._imwrite(self.folder / "rgb" / name, cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
        raw = np.clip(np.round(frame.depth_m * self.K.depth_scale), 0, 65535).astype(np.uint16)
        self._imwrite(self.folder / "depth" / name, raw)
        if frame.gt_labels is not None and (self.folder / "labels").is_dir():
            self._imwrite(self.folder / "labels" / name, frame.gt_labels.astype(np.uint8))
        self._rgb.write(f"{frame.t:.6f} rgb/{name}\n")
        self._depth.write(f"{frame.t:.6f} depth/{name}\n")
        if T_world_cam is not None:
            self._gt.write(
                format_trajectory(np.array([frame.t]), T_world_cam[None]).splitlines()[1] + "\n"
            )
        self.count += 1

    def close(self) -> None:
        for fh in (self._rgb, self._depth, self._gt):
            if not fh.closed:
                fh.flush()
                os.fsync(fh.fileno())
                fh.close()

    def __enter__(self) -> TumWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
