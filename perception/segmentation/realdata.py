"""Real bridge photographs with element labels (the SBCIV layout), read into Tokaido ids.

A folder holds ``images/<name>.jpg``, ``labels/<name>.png`` (8-bit SBCIV class ids, same size as
the image) and optionally ``index.csv`` with the data set's own split per image (column
``sbciv_split``). SBCIV's classes are mapped onto the Tokaido ids the network outputs
(``SBCIV_TO_TOKAIDO``). The train / validation split is the data set's own split column (its
``val`` and ``test`` rows are validation); an image without a row falls back to a hash of its file
name, so the split never depends on the order files are listed in or on which other files exist.

Pure (numpy, opencv): reading the folder is the only file access.
"""

from __future__ import annotations

import csv
import hashlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from core.labels import Label

SBCIV_CLASSES: tuple[str, ...] = (
    "background",
    "bearing",
    "bracing",
    "deck",
    "floor_beam",
    "girder",
    "pier",
)
"""SBCIV class names by id (0..6)."""

SBCIV_TO_TOKAIDO = np.array(
    [
        Label.NONBRIDGE,  # 0 background: sky, vegetation, ground, anything not bridge
        Label.NONSTRUCTURAL,  # 1 bearing
        Label.NONSTRUCTURAL,  # 2 bracing
        Label.SLAB,  # 3 deck
        Label.BEAM,  # 4 floor beam
        Label.BEAM,  # 5 girder
        Label.COLUMN,  # 6 pier: pier columns, pier caps, abutments
    ],
    dtype=np.uint8,
)
"""Lookup table SBCIV id -> Tokaido id."""

VAL_SPLITS = ("val", "test")
"""Values of the data set's split column that this project uses for validation."""

HASH_VAL_PERCENT = 10
"""Without a split column: an image is validation when sha1(file name) mod 100 < this."""


def to_tokaido(sbciv: np.ndarray, path: str | Path = "labels") -> np.ndarray:
    """(H, W) SBCIV ids to Tokaido ids; an id outside 0..6 is an error naming ``path``."""
    sbciv = np.asarray(sbciv)
    if sbciv.size and int(sbciv.max()) >= len(SBCIV_TO_TOKAIDO):
        raise ValueError(
            f"{path}: SBCIV id {int(sbciv.max())} is not a class (expected 0..{len(SBCIV_CLASSES) - 1})"
        )
    return SBCIV_TO_TOKAIDO[sbciv]


def hash_split(name: str) -> str:
    """``train`` or ``val`` from the file name alone (stable across machines and Python runs)."""
    digest = hashlib.sha1(Path(name).name.encode("utf-8")).hexdigest()
    return "val" if int(digest, 16) % 100 < HASH_VAL_PERCENT else "train"


def read_split_column(index_csv: Path) -> dict[str, str]:
    """Image file name -> the data set's own split (``train``/``val``/``test``) from index.csv."""
    with index_csv.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    if rows and ("image" not in rows[0] or "sbciv_split" not in rows[0]):
        raise ValueError(f"{index_csv}: needs columns 'image' and 'sbciv_split'")
    return {r["image"]: r["sbciv_split"].strip().lower() for r in rows}


def split_of(name: str, splits: dict[str, str]) -> str:
    """``train`` or ``val`` for one image: the data set's split where it has one, else the hash."""
    own = splits.get(Path(name).name)
    if own is None:
        return hash_split(name)
    return "val" if own in VAL_SPLITS else "train"


@dataclass(frozen=True)
class RealItem:
    """One labelled photograph of the folder."""

    name: str
    image: Path
    label: Path
    split: str
    """``train`` or ``val``."""


def list_real(folder: str | Path) -> list[RealItem]:
    """Every image of a SBCIV-layout folder that has a label, sorted by name, with its split."""
    folder = Path(folder)
    images_dir, labels_dir = folder / "images", folder / "labels"
    if not images_dir.is_dir() or not labels_dir.is_dir():
        raise FileNotFoundError(f"{folder}: expected images/ and labels/ (the SBCIV layout)")
    index = folder / "index.csv"
    splits = read_split_column(index) if index.is_file() else {}
    items = []
    for img in sorted(images_dir.iterdir()):
        if img.suffix.lower() not in (".jpg", ".jpeg", ".png"):
            continue
        lab = labels_dir / f"{img.stem}.png"
        if not lab.is_file():
            raise FileNotFoundError(f"{lab}: missing (every image needs its label)")
        items.append(RealItem(img.name, img, lab, split_of(img.name, splits)))
    if not items:
        raise FileNotFoundError(f"{images_dir}: no .jpg or .png images")
    return items


def read_real(
    item: RealItem, size: tuple[int, int] | None = (640, 480)
) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) uint8 RGB and (H, W) uint8 Tokaido ids, resized to ``size`` = (width, height)
    (area for the image, nearest for the labels) unless None; raises naming a bad file."""
    bgr = cv2.imread(str(item.image), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"{item.image}: missing or not an image")
    lab = cv2.imread(str(item.label), cv2.IMREAD_UNCHANGED)
    if lab is None or lab.ndim != 2 or lab.shape != bgr.shape[:2]:
        raise ValueError(f"{item.label}: unreadable, not single-channel, or not the image's size")
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    tok = to_tokaido(lab, item.label)
    if size is not None and (rgb.shape[1], rgb.shape[0]) != tuple(size):
        shrink = rgb.shape[1] > size[0]
        rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
        tok = cv2.resize(tok, size, interpolation=cv2.INTER_NEAREST)
    return rgb, tok


def load_real_arrays(
    folder: str | Path, split: str, width: int, height: int
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The ``split`` images at the network input size: (N, h, w, 3) uint8, (N, h, w) uint8 ids,
    and their file names. The image goes through 640x480 first, as ``seg eval`` scores it."""
    from perception.segmentation.segmenter import preprocess

    xs, ys, names = [], [], []
    for item in list_real(folder):
        if item.split != split:
            continue
        rgb, lab = read_real(item)
        xs.append(preprocess(rgb, width, height)[0].transpose(1, 2, 0).astype(np.uint8))
        ys.append(cv2.resize(lab, (width, height), interpolation=cv2.INTER_NEAREST))
        names.append(item.name)
    if not xs:
        raise FileNotFoundError(f"{folder}: no images in the {split!r} split")
    return np.stack(xs), np.stack(ys), names
