"""``bridge-inspect seg``: dataset rendering, predict and eval end to end on a tiny set."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from executive.cli import main
from executive.commands.seg import labelled_images, sample_view, tum_folders
from perception.segmentation import MODEL_PATH, Segmenter
from sim.world import load_world


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("segset")
    argv = ["seg", "dataset", "--worlds", "random", "viaduct_2", "--random-worlds", "1"]
    argv += ["--out", str(out), "--frames", "6", "--width", "160", "--height", "120"]
    assert main(argv) == 0
    return out


def test_dataset_layout(tiny_set: Path) -> None:
    folders = tum_folders(tiny_set)
    assert [f.name for f in folders] == ["random_0000", "viaduct_2"]
    manifest = json.loads((tiny_set / "dataset.json").read_text())
    assert manifest["frames"] == 6 and len(manifest["worlds"]) == 2
    assert (tiny_set / "worlds" / "random-0000.yaml").is_file()
    for folder in folders:
        pairs = labelled_images(folder)
        assert len(pairs) == 3
        lab = cv2.imread(str(pairs[0][1]), cv2.IMREAD_UNCHANGED)
        assert lab.shape == (120, 160) and lab.dtype == np.uint8
        assert lab.max() <= 8 and (lab > 0).mean() >= 0.25


def test_views_are_seeded_and_off_the_columns() -> None:
    world = load_world("viaduct_6")
    a = [sample_view(world, np.random.default_rng(5), elevated=False) for _ in range(2)]
    np.testing.assert_array_equal(a[0], a[1])
    rng = np.random.default_rng(6)
    for _ in range(30):
        T = sample_view(world, rng, elevated=False)
        x, y, z = T[:3, 3]
        assert 0.1 <= z <= 1.7
        assert all(max(abs(x - c.x), abs(y - c.y)) > 0.5 for c in world.columns)
    up = sample_view(world, rng, elevated=True)
    assert up[2, 3] > world.deck.soffit + world.deck.thickness
    assert up[2, 2] < 0  # optical axis points down


def test_eval_of_ground_truth_is_perfect(tiny_set: Path, tmp_path: Path, capsys) -> None:
    folder = tiny_set / "viaduct_2"
    pred = tmp_path / "pred"
    pred.mkdir()
    for _, label in labelled_images(folder):
        shutil.copy(label, pred / label.name)
    out_json = tmp_path / "scores.json"
    assert main(["seg", "eval", str(folder), "--pred", str(pred), "--json", str(out_json)]) == 0
    text = capsys.readouterr().out
    assert "confusion matrix" in text
    scores = json.loads(out_json.read_text())["pooled"]
    assert scores["pixel_accuracy"]["column"] == 1.0
    assert scores["miou"] == 1.0


@pytest.mark.skipif(not MODEL_PATH.is_file(), reason="shipped model not built yet")
def test_predict_writes_a_label_per_image(tiny_set: Path, tmp_path: Path) -> None:
    folder = tiny_set / "random_0000"
    assert main(["seg", "predict", str(folder), "--out", str(tmp_path), "--color"]) == 0
    for rgb, _ in labelled_images(folder):
        lab = cv2.imread(str(tmp_path / rgb.name), cv2.IMREAD_UNCHANGED)
        assert lab.shape == (120, 160) and 1 <= lab.min() and lab.max() <= 8
        assert (tmp_path / f"{rgb.stem}_color.png").is_file()


def test_bad_input_exits_2(tmp_path: Path, capsys) -> None:
    assert main(["seg", "eval", str(tmp_path / "nope")]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["seg", "dataset", "--worlds", "no_such_world", "--out", str(tmp_path)]) == 2
    assert "no_such_world" in capsys.readouterr().err
    assert (
        main(["seg", "train", "--data", str(tmp_path), "--out", "m.onnx", "--input-size", "7"]) == 2
    )
    assert (
        main(["seg", "train", "--data", str(tmp_path), "--out", "m.onnx", "--channels", "8,8"]) == 2
    )
    assert "--channels" in capsys.readouterr().err


def test_train_cli_builds_the_requested_channels(tiny_set: Path, tmp_path: Path) -> None:
    pytest.importorskip("torch")
    out = tmp_path / "m.onnx"
    argv = ["seg", "train", "--data", str(tiny_set), "--out", str(out), "--epochs", "1"]
    argv += ["--batch", "2", "--threads", "1", "--input-size", "128x96", "--crop", "none"]
    argv += ["--channels", "8,8,16,16,24,16", "--history", str(tmp_path / "h.json")]
    assert main(argv) == 0
    seg = Segmenter(out, threads=1)
    assert seg.metadata["channels"] == "8,8,16,16,24,16"
    assert (seg.input_width, seg.input_height) == (128, 96)
    history = json.loads((tmp_path / "h.json").read_text())
    assert history["config"]["width"] == [8, 8, 16, 16, 24, 16]
    assert len(history["epochs"]) == 1


def real_folder(root: Path) -> Path:
    """Two 'photographs' in the SBCIV layout: the left half background, the right half pier."""
    (root / "images").mkdir(parents=True)
    (root / "labels").mkdir()
    rng = np.random.default_rng(0)
    for name in ("a", "b"):
        img = rng.integers(0, 255, size=(96, 128, 3)).astype(np.uint8)
        lab = np.zeros((96, 128), np.uint8)
        lab[:, 64:] = 6
        cv2.imwrite(str(root / "images" / f"{name}.jpg"), img)
        cv2.imwrite(str(root / "labels" / f"{name}.png"), lab)
    (root / "index.csv").write_text("image,sbciv_split\na.jpg,train\nb.jpg,val\n")
    return root


def test_eval_real_photographs(tmp_path: Path, capsys) -> None:
    """seg eval --real scores the validation split at 640x480 with the pier as column."""
    real = real_folder(tmp_path / "real")
    out_json = tmp_path / "scores.json"
    assert (
        main(["seg", "eval", "--real", str(real), "--threads", "1", "--json", str(out_json)]) == 0
    )
    text = capsys.readouterr().out
    assert "1 real photographs (val split)" in text and "bridge-vs-background IoU" in text
    result = json.loads(out_json.read_text())["real"]
    assert result["images"] == 1 and result["split"] == "val"
    support = result["pooled"]["support"]
    assert support["column"] == support["nonbridge"] == 320 * 480
    cm = np.array(result["pooled"]["confusion"])
    tp = cm[4, 4]
    predicted = cm[:, 4].sum()
    assert result["column"]["recall"] == pytest.approx(tp / (320 * 480))
    if predicted:
        assert result["column"]["precision"] == pytest.approx(tp / predicted)
    assert (
        main(["seg", "eval", "--real", str(real), "--split", "all", "--json", str(out_json)]) == 0
    )
    assert json.loads(out_json.read_text())["real"]["images"] == 2
    assert main(["seg", "eval"]) == 2
    assert "--real" in capsys.readouterr().err


def test_train_cli_with_real_photographs_and_init(tiny_set: Path, tmp_path: Path) -> None:
    pytest.importorskip("torch")
    real = real_folder(tmp_path / "real")
    first = tmp_path / "first.onnx"
    common = ["--epochs", "1", "--batch", "2", "--threads", "1", "--input-size", "128x96"]
    common += ["--crop", "none", "--channels", "8,8,16,16,24,16"]
    assert main(["seg", "train", "--data", str(tiny_set), "--out", str(first), *common]) == 0
    out, hist = tmp_path / "m.onnx", tmp_path / "h.json"
    argv = ["seg", "train", "--data", str(tiny_set), "--out", str(out), *common]
    argv += ["--real", str(real), "--real-repeat", "3", "--init", str(first), "--camera-aug"]
    argv += ["--zoom-out-prob", "0.5", "--history", str(hist)]
    argv += ["--real-beam-or-slab", "--column-iou-weight", "0.5"]
    assert main(argv) == 0
    history = json.loads(hist.read_text())
    assert history["config"]["real_beam_or_slab"] is True
    assert history["config"]["column_iou_weight"] == 0.5
    assert history["real_train"] == ["a.jpg"] and history["real_val"] == ["b.jpg"]
    epoch = history["epochs"][0]
    assert 0.0 <= epoch["val_real_bridge_iou"] <= 1.0 and "val_selection" in epoch
    seg = Segmenter(out, threads=1)
    assert seg.metadata["real_val_images"] == "b.jpg" and seg.metadata["init"] == "first.onnx"
