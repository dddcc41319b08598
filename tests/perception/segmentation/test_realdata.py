"""Real labelled photographs (SBCIV layout): class mapping, the fixed split, the reader."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from core.labels import Label
from perception.segmentation.realdata import (
    SBCIV_CLASSES,
    hash_split,
    list_real,
    load_real_arrays,
    read_real,
    split_of,
    to_tokaido,
)


def test_sbciv_ids_map_to_tokaido_ids() -> None:
    sbciv = np.arange(7, dtype=np.uint8).reshape(1, 7)
    expected = [
        Label.NONBRIDGE,  # background
        Label.NONSTRUCTURAL,  # bearing
        Label.NONSTRUCTURAL,  # bracing
        Label.SLAB,  # deck
        Label.BEAM,  # floor beam
        Label.BEAM,  # girder
        Label.COLUMN,  # pier
    ]
    assert SBCIV_CLASSES[6] == "pier" and SBCIV_CLASSES[3] == "deck"
    np.testing.assert_array_equal(to_tokaido(sbciv), [expected])
    assert to_tokaido(sbciv).dtype == np.uint8
    with pytest.raises(ValueError, match="bad.png: SBCIV id 7"):
        to_tokaido(np.array([[0, 7]], np.uint8), "bad.png")


def test_split_uses_the_data_sets_column_then_a_name_hash() -> None:
    splits = {"0.jpg": "train", "1.jpg": "val", "2.jpg": "test"}
    assert split_of("0.jpg", splits) == "train"
    assert split_of("1.jpg", splits) == "val"
    assert split_of("2.jpg", splits) == "val"  # test rows are validation too
    # not in the column: sha1 of the file name mod 100 < 10 is validation
    # (sha1("e.jpg") mod 100 = 1, sha1("a.jpg") mod 100 = 25)
    assert split_of("e.jpg", splits) == hash_split("e.jpg") == "val"
    assert split_of("a.jpg", {}) == "train"
    assert hash_split("some/dir/e.jpg") == "val"  # the file name, not the folder


def write_folder(root: Path, names: list[str], index: dict[str, str] | None) -> None:
    (root / "images").mkdir(parents=True)
    (root / "labels").mkdir()
    for k, name in enumerate(names):
        img = np.full((60, 80, 3), 40 * k, np.uint8)
        lab = np.zeros((60, 80), np.uint8)
        lab[:, 40:] = 6  # pier on the right half
        cv2.imwrite(str(root / "images" / name), img)
        cv2.imwrite(str(root / "labels" / f"{Path(name).stem}.png"), lab)
    if index is not None:
        rows = ["image,width,height,sbciv_split"]
        rows += [f"{n},80,60,{s}" for n, s in index.items()]
        (root / "index.csv").write_text("\n".join(rows) + "\n")


def test_split_is_the_same_whatever_else_is_in_the_folder(tmp_path: Path) -> None:
    names = ["b.jpg", "a.jpg", "e.jpg", "d.jpg"]
    write_folder(tmp_path / "one", names, {"a.jpg": "val", "b.jpg": "train"})
    write_folder(tmp_path / "two", names[:3][::-1], {"b.jpg": "train", "a.jpg": "val"})
    one = {it.name: it.split for it in list_real(tmp_path / "one")}
    two = {it.name: it.split for it in list_real(tmp_path / "two")}
    assert one == {"a.jpg": "val", "b.jpg": "train", "d.jpg": "train", "e.jpg": "val"}
    assert all(two[k] == one[k] for k in two)
    assert [it.name for it in list_real(tmp_path / "one")] == sorted(names)


def test_reader_maps_and_resizes(tmp_path: Path) -> None:
    write_folder(tmp_path, ["a.jpg", "b.jpg"], {"a.jpg": "val", "b.jpg": "train"})
    item = list_real(tmp_path)[0]
    rgb, lab = read_real(item)
    assert rgb.shape == (480, 640, 3) and lab.shape == (480, 640)
    assert set(np.unique(lab)) == {Label.NONBRIDGE, Label.COLUMN}
    assert (lab[:, 320:] == Label.COLUMN).all() and (lab[:, :320] == Label.NONBRIDGE).all()
    x, y, names = load_real_arrays(tmp_path, "val", 64, 48)
    assert names == ["a.jpg"] and x.shape == (1, 48, 64, 3) and y.shape == (1, 48, 64)
    with pytest.raises(FileNotFoundError, match="'test' split"):
        load_real_arrays(tmp_path, "test", 64, 48)


def test_bad_folders_name_the_culprit(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="SBCIV layout"):
        list_real(tmp_path)
    write_folder(tmp_path / "d", ["a.jpg"], None)
    (tmp_path / "d" / "labels" / "a.png").unlink()
    with pytest.raises(FileNotFoundError, match="a.png: missing"):
        list_real(tmp_path / "d")
