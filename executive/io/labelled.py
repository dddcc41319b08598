"""Labelled image folders: TUM RGB-D folders whose ``labels/`` hold a Tokaido id image per
``rgb/`` image (what ``bridge-inspect sim record`` and ``seg dataset`` write). Shared by the
``seg`` commands, their calibration and ``benchmarks/segmentation.py``."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def tum_folders(root: Path) -> list[Path]:
    """``root`` itself when it is a TUM folder, else its sub-folders that are, sorted."""
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: not a folder")
    if (root / "rgb.txt").is_file():
        return [root]
    found = sorted(p.parent for p in root.glob("*/rgb.txt"))
    if not found:
        raise FileNotFoundError(f"{root}: no TUM folder (rgb.txt) in it or below it")
    return found


def labelled_images(folder: Path) -> list[tuple[Path, Path]]:
    """(rgb, label) paths of a TUM folder, in rgb.txt order; every image must have its label."""
    from executive.io.tum import DatasetError, _read_list

    pairs = []
    for _, rel in _read_list(folder / "rgb.txt"):
        rgb = folder / rel
        label = folder / "labels" / Path(rel).name
        if not label.is_file():
            raise DatasetError(f"{label}: missing (seg needs labels/ beside rgb/)")
        pairs.append((rgb, label))
    return pairs


def read_pair(rgb_path: Path, label_path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) RGB uint8 and (H, W) uint8 ids; raises DatasetError naming a bad file."""
    import cv2

    from executive.io.tum import DatasetError

    bgr = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DatasetError(f"{rgb_path}: missing or not an image")
    lab = cv2.imread(str(label_path), cv2.IMREAD_UNCHANGED)
    if lab is None or lab.ndim != 2 or lab.shape != bgr.shape[:2]:
        raise DatasetError(f"{label_path}: unreadable, not single-channel, or not the rgb's size")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), lab
