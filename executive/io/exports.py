"""The map in the formats other tools read (docs/map-schema.md): the SLAM's map points as PLY
with a label and a column instance per point (CloudCompare, Open3D, MeshLab), and the occupancy
grid as a Nav2 ``map_server`` map (PGM + YAML). The runner writes them into the run folder at
the end of a mission, beside ``map.json`` and ``map_points.npy``; every file appears whole
(``executive.io.atomic``) or not at all.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from core.labels import LABEL_COLORS, NUM_CLASSES
from executive.io.atomic import write_bytes_atomic, write_text_atomic
from mapping.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

PLY_NAME = "map_points.ply"
GRID_STEM = "occupancy"
"""``occupancy.pgm`` and ``occupancy.yaml`` (the YAML names the image)."""
OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.25
"""Nav2's defaults: ``map_server`` reads a pixel p as occupied when (255 - p) / 255 > 0.65 and
free when it is < 0.25 (``negate: 0``)."""
PGM_OCCUPIED = 0
PGM_FREE = 254
PGM_UNKNOWN = 128
"""Grey for unknown cells. ``map_saver``'s 205 reads back as free under ``free_thresh: 0.25``
((255 - 205) / 255 = 0.196), so unknown is written mid-band: (255 - 128) / 255 = 0.498."""

_PLY_DTYPE = np.dtype(
    [
        ("x", "<f4"),
        ("y", "<f4"),
        ("z", "<f4"),
        ("red", "u1"),
        ("green", "u1"),
        ("blue", "u1"),
        ("label", "u1"),
        ("instance", "<i4"),
    ]
)
_PLY_HEADER_PROPS = "".join(
    f"property {dict(f4='float', u1='uchar', i4='int')[_PLY_DTYPE[name].str[1:]]} {name}\n"
    for name in _PLY_DTYPE.names or ()
)
"""The PLY header's property lines, from ``_PLY_DTYPE``."""


# --- PLY ---------------------------------------------------------------------------------------
def ply_bytes(xyz: np.ndarray, labels: np.ndarray, instances: np.ndarray) -> bytes:
    """A binary little-endian PLY of (N, 3) points (metres), their (N,) Tokaido label ids and
    (N,) column ids (-1: no column); each point is also coloured by its label."""
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    labels = np.asarray(labels).reshape(-1)
    instances = np.asarray(instances).reshape(-1)
    n = len(xyz)
    if len(labels) != n or len(instances) != n:
        raise ValueError(f"ply: {n} points but {len(labels)} labels, {len(instances)} instances")
    if n and (labels.min() < 0 or labels.max() >= NUM_CLASSES):
        raise ValueError(f"ply: label ids must lie in [0, {NUM_CLASSES})")
    rec = np.zeros(n, dtype=_PLY_DTYPE)
    rec["x"], rec["y"], rec["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    rgb = LABEL_COLORS[labels.astype(np.int64)]
    rec["red"], rec["green"], rec["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    rec["label"] = labels
    rec["instance"] = instances
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        "comment bridge-inspector map points: SLAM map frame, metres\n"
        "comment label: Tokaido id (0 unlabeled 1 nonbridge 2 slab 3 beam 4 column "
        "5 nonstructural 6 rail 7 sleeper 8 other); instance: column id, -1 none\n"
        f"element vertex {n}\n{_PLY_HEADER_PROPS}end_header\n"
    )
    return header.encode("ascii") + rec.tobytes()


def write_ply(
    path: str | os.PathLike, xyz: np.ndarray, labels: np.ndarray, instances: np.ndarray
) -> None:
    """``ply_bytes`` written atomically (StorageError on a full disk)."""
    write_bytes_atomic(path, ply_bytes(xyz, labels, instances))


def read_ply(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 3) float32 points, (N,) labels and (N,) instances of a PLY ``write_ply`` wrote;
    ValueError naming the file for anything else."""
    data = Path(path).read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise ValueError(f"{path}: not a PLY file")
    header = data[:end].decode("ascii", "replace").splitlines()
    if "format binary_little_endian 1.0" not in header:
        raise ValueError(f"{path}: not a binary little-endian PLY")
    props = [ln.split()[-1] for ln in header if ln.startswith("property ")]
    if props != list(_PLY_DTYPE.names or ()):
        raise ValueError(f"{path}: properties {props}, expected {list(_PLY_DTYPE.names or ())}")
    n = next(int(ln.split()[2]) for ln in header if ln.startswith("element vertex "))
    body = data[end + len(b"end_header\n") :]
    if len(body) != n * _PLY_DTYPE.itemsize:
        raise ValueError(f"{path}: {len(body)} bytes of data for {n} points")
    rec = np.frombuffer(body, dtype=_PLY_DTYPE)
    xyz = np.stack([rec["x"], rec["y"], rec["z"]], axis=1)
    return xyz, rec["label"].copy(), rec["instance"].astype(np.int32)


def point_labels(
    ids: np.ndarray, mapper: Any, mixed_ids: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(N,) uint8 label and (N,) int32 column id (-1: none) of SLAM map points ``ids``, from a
    ``mapping.ColumnMapper``'s votes and instances. ``mixed_ids``: the mapper saw the ids through
    ``mapping.dense.mix_ids`` (SLAM id i as 2 i). A mapper without votes (a test fake) gives
    label 0 and no column."""
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    keys = 2 * ids if mixed_ids else ids
    labels = np.zeros(len(ids), dtype=np.uint8)
    instances = np.full(len(ids), -1, dtype=np.int32)
    votes = getattr(mapper, "votes", None)
    if votes is not None and hasattr(votes, "majority_labels"):
        labels = votes.majority_labels(keys)
    tracker = getattr(mapper, "tracker", None)
    if tracker is not None and len(ids):
        inst = np.asarray(tracker.instance_of(keys), dtype=np.int64)
        columns = np.array([int(c.id) for c in mapper.columns()], dtype=np.int64)
        instances = np.where(np.isin(inst, columns), inst, -1).astype(np.int32)
    return labels, instances


# --- Nav2 map ----------------------------------------------------------------------------------
def pgm_bytes(occupancy: np.ndarray) -> bytes:
    """A binary PGM (P5) of an (H, W) occupancy layer (-1 / 0 / 100; row i along +y): free
    254, occupied 0, unknown 128; the image's top row is the grid's last (``map_server`` puts
    the image's bottom-left pixel at the origin)."""
    occ = np.asarray(occupancy)
    if occ.ndim != 2:
        raise ValueError(f"occupancy grid of shape {occ.shape}: expected (H, W)")
    pix = np.full(occ.shape, PGM_UNKNOWN, dtype=np.uint8)
    pix[occ == FREE] = PGM_FREE
    pix[occ == OCCUPIED] = PGM_OCCUPIED
    h, w = occ.shape
    return f"P5\n# bridge-inspector occupancy grid\n{w} {h}\n255\n".encode("ascii") + (
        np.ascontiguousarray(pix[::-1]).tobytes()
    )


def nav2_yaml(image: str, resolution_m: float, origin_xy: np.ndarray) -> str:
    """The ``map_server`` YAML of an image: trinary mode, cell side, bottom-left corner
    [x, y, yaw] in the map frame (metres, radians)."""
    x, y = (float(v) for v in np.asarray(origin_xy, dtype=float).reshape(2))
    return (
        f"image: {image}\n"
        "mode: trinary\n"
        f"resolution: {float(resolution_m)!r}\n"
        f"origin: [{x!r}, {y!r}, 0.0]\n"
        "negate: 0\n"
        f"occupied_thresh: {OCCUPIED_THRESH}\n"
        f"free_thresh: {FREE_THRESH}\n"
    )


def write_nav2_map(grid: OccupancyGrid, folder: str | os.PathLike, stem: str = GRID_STEM) -> Path:
    """``stem.pgm`` then ``stem.yaml`` in ``folder`` (atomically, the YAML last so that it
    never names a missing image); returns the YAML's path."""
    folder = Path(folder)
    write_bytes_atomic(folder / f"{stem}.pgm", pgm_bytes(grid.occupancy))
    path = folder / f"{stem}.yaml"
    write_text_atomic(path, nav2_yaml(f"{stem}.pgm", grid.resolution_m, grid.origin_xy))
    return path


def read_nav2_map(yaml_path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, float]:
    """(H, W) int8 occupancy (row i along +y), origin xy and resolution of a ``map_server``
    map, read with ``map_server``'s trinary rule (grey images; ``negate`` honoured)."""
    import yaml

    p = Path(yaml_path)
    meta = yaml.safe_load(p.read_text(encoding="utf-8"))
    if not isinstance(meta, dict) or not {"image", "resolution", "origin"} <= set(meta):
        raise ValueError(f"{p}: not a map_server YAML (image, resolution, origin)")
    if str(meta.get("mode", "trinary")) != "trinary":
        raise ValueError(f"{p}: mode {meta['mode']}: only trinary maps are read")
    pix = _read_pgm(p.parent / str(meta["image"]))
    shade = pix.astype(np.float64) / 255.0
    occ = shade if int(meta.get("negate", 0)) else 1.0 - shade
    out = np.full(pix.shape, UNKNOWN, dtype=np.int8)
    out[occ > float(meta["occupied_thresh"])] = OCCUPIED
    out[occ < float(meta["free_thresh"])] = FREE
    origin = np.asarray(meta["origin"], dtype=float)
    return out[::-1].copy(), origin[:2], float(meta["resolution"])


def _read_pgm(path: Path) -> np.ndarray:
    data = path.read_bytes()
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:  # magic, width, height, maxval; comments start with #
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        if data[pos : pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        start = pos
        while pos < len(data) and not data[pos : pos + 1].isspace():
            pos += 1
        tokens.append(data[start:pos])
    if tokens[0] != b"P5" or int(tokens[3]) != 255:
        raise ValueError(f"{path}: not an 8-bit binary PGM")
    w, h = int(tokens[1]), int(tokens[2])
    body = data[pos + 1 : pos + 1 + w * h]
    if len(body) != w * h:
        raise ValueError(f"{path}: {len(body)} bytes of pixels for {w}x{h}")
    return np.frombuffer(body, dtype=np.uint8).reshape(h, w)


# --- the run folder ----------------------------------------------------------------------------
def write_exports(out: str | os.PathLike, wm: Any) -> list[str]:
    """The exports of a mission's world model into its run folder: ``map_points.ply`` (the
    points of ``map_points.npy``, same order) and, once a grid was built, ``occupancy.pgm`` +
    ``occupancy.yaml``. Returns the names written."""
    out = Path(out)
    written = []
    ids, xyz = wm.services.slam.map_points()
    labels, instances = point_labels(
        ids, wm.services.mapper, mixed_ids=wm.services.dense is not None
    )
    write_ply(out / PLY_NAME, xyz, labels, instances)
    written.append(PLY_NAME)
    if isinstance(wm.costmap.grid, OccupancyGrid):
        write_nav2_map(wm.costmap.grid, out)
        written += [f"{GRID_STEM}.pgm", f"{GRID_STEM}.yaml"]
    return written
