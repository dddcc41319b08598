"""The geometric column cue: synthetic clouds with hand-checkable counts, its vote beside the
labels, and the ``none`` segmenter whose columns come from geometry alone."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from core.camera import CameraIntrinsics, RgbdFrame
from core.labels import Label
from mapping.boxes import fit_box
from mapping.geometry_cue import GeometryCue, GeometryCueParams, column_evidence
from mapping.mapper import ColumnMapper, MappingParams
from mapping.votes import LabelVotes
from perception.segmentation import NoSegmenter, make_segmenter

STEP = 0.05


def box_surface(cx: float, cy: float, w: float, d: float, h: float) -> np.ndarray:
    """Points every 5 cm on the four side faces of an upright box, z from 0.1 m to ``h``."""
    zs = np.arange(0.1, h, STEP)
    rims = []
    for x in np.arange(cx - w / 2, cx + w / 2 + 1e-9, STEP):
        rims += [(x, cy - d / 2), (x, cy + d / 2)]
    for y in np.arange(cy - d / 2, cy + d / 2 + 1e-9, STEP):
        rims += [(cx - w / 2, y), (cx + w / 2, y)]
    xy = np.unique(np.round(np.array(rims), 6), axis=0)
    return np.column_stack([np.repeat(xy, len(zs), axis=0), np.tile(zs, len(xy))])


def scene() -> tuple[list[np.ndarray], np.ndarray]:
    """Two 1 x 1 m columns 3 m tall, a 10 m x 0.3 m wall 3 m tall, floor points (z <= 5 cm)
    and the same floor lifted into a 0.1-0.25 m layer of clutter away from everything."""
    rng = np.random.default_rng(0)
    c1 = box_surface(0.0, 0.0, 1.0, 1.0, 3.0)
    c2 = box_surface(4.0, 0.0, 1.0, 1.0, 3.0)
    wall = box_surface(2.0, 4.0, 10.0, 0.3, 3.0)
    floor = np.column_stack([rng.uniform(-3, 8, (2000, 2)), rng.uniform(0.0, 0.05, 2000)])
    clutter = np.column_stack(
        [rng.uniform(-3, 8, 300), rng.uniform(-6, -2, 300), rng.uniform(0.1, 0.25, 300)]
    )
    parts = [c1, c2, wall, floor, clutter]
    return parts, np.vstack(parts)


def test_columns_found_wall_floor_and_clutter_not() -> None:
    parts, xyz = scene()
    hit = column_evidence(xyz)
    bounds = np.cumsum([0] + [len(p) for p in parts])
    counts = [int(hit[a:b].sum()) for a, b in zip(bounds[:-1], bounds[1:])]
    # 1 x 1 m at 5 cm: 80 rim positions x 58 heights (0.10 .. 2.95) = 4640 points per column
    assert [len(p) for p in parts[:2]] == [80 * 58, 80 * 58]
    assert counts == [80 * 58, 80 * 58, 0, 0, 0]


def test_a_short_column_a_lone_post_and_a_floating_block_are_not_columns() -> None:
    short = box_surface(0.0, 0.0, 1.0, 1.0, 1.2)  # tops out below min_height_m = 1.5
    post = box_surface(5.05, 0.05, 0.0, 0.0, 3.0)  # a pole: one tall cell < min_cells
    floating = box_surface(10.0, 0.0, 1.0, 1.0, 3.0)
    floating = floating[floating[:, 2] >= 1.0]  # starts 1 m above the floor
    assert not column_evidence(np.vstack([short, post, floating])).any()
    # the same short column is one when the rule asks for 1 m only
    assert column_evidence(short, GeometryCueParams(min_height_m=1.0)).all()


def test_faces_seen_only_from_near_are_the_column_s_where_its_blob_is_one() -> None:
    """A level camera at 0.2 m sees a face to 1.5 m only from about 3 m: a column whose -x face
    was seen from afar in three cells, every face only from near elsewhere (up to 0.55 m). All
    of its faces are column evidence, and the box fitted to them is the column's, not the 0.2 m
    square 0.4 m off centre that the points of its three tall cells give."""
    col = box_surface(0.0, 0.0, 1.0, 1.0, 3.0)
    far = (np.abs(col[:, 0] + 0.5) < 1e-6) & (np.abs(col[:, 1]) < 0.14)  # 5 rims, 3 cells
    seen = far | (col[:, 2] <= 0.56)
    assert far.sum() == 5 * 58 and seen.sum() == 5 * 58 + 75 * 10
    view = np.array([-3.0, 0.0])
    sliver = fit_box(col[far], viewpoint_xy=view)
    assert sliver is not None and sliver.center_xy[0] == pytest.approx(-0.4, abs=0.01)
    hit = column_evidence(col[seen])
    assert hit.all()
    box = fit_box(col[seen][hit], viewpoint_xy=view)
    assert box is not None
    np.testing.assert_allclose(box.center_xy, [0.0, 0.0], atol=0.02)
    np.testing.assert_allclose(box.size, [1.0, 1.0], atol=0.05)
    # points over a low face cell far above the blob's tallest run (the deck) are not its
    deck = np.column_stack([np.full(5, -0.5), np.linspace(0.2, 0.4, 5), np.full(5, 4.0)])
    assert not column_evidence(np.vstack([col[seen], deck]))[-5:].any()
    # without the cells seen from afar the same low faces are no column (low clutter)
    assert not column_evidence(col[seen & ~far]).any()


def test_gaps_in_a_face_up_to_max_gap_are_bridged() -> None:
    col = box_surface(0.0, 0.0, 1.0, 1.0, 3.0)
    gap = col[(col[:, 2] < 0.6) | (col[:, 2] > 1.0)]  # 0.6 .. 1.0 unseen: a 0.4 m gap
    assert column_evidence(gap).all()
    assert not column_evidence(gap, GeometryCueParams(max_gap_m=0.2)).any()


def test_a_wall_seen_to_full_height_only_in_patches_is_still_a_wall() -> None:
    wall = box_surface(0.0, 0.0, 10.0, 0.3, 3.0)
    x = wall[:, 0]
    patchy = wall[(wall[:, 2] < 1.0) | (np.floor(x) % 3 == 0)]  # tall every third metre
    assert not column_evidence(patchy).any()
    # cut into 1 m pieces 1 m apart, the pieces are short enough to be columns
    pieces = wall[np.floor(x) % 2 == 0]
    assert column_evidence(pieces).all()


def test_non_finite_points_and_empty_input() -> None:
    col = box_surface(0.0, 0.0, 1.0, 1.0, 3.0)
    xyz = np.vstack([col, [[np.nan, 0.0, 1.0], [0.0, np.inf, 1.0]]])
    hit = column_evidence(xyz)
    assert hit[: len(col)].all() and not hit[len(col) :].any()
    assert column_evidence(np.zeros((0, 3))).shape == (0,)


def test_params_are_checked() -> None:
    with pytest.raises(ValueError, match="floor_band_m"):
        GeometryCueParams(floor_band_m=2.0)
    with pytest.raises(ValueError, match="weight"):
        GeometryCueParams(weight=0)


def test_cue_recomputes_at_its_rate_and_selects_observed_ids() -> None:
    parts, xyz = scene()
    ids = np.arange(len(xyz), dtype=np.int64) * 2 + 1  # voxel-like ids
    cue = GeometryCue(GeometryCueParams(every_frames=3))
    assert cue.update(ids, xyz) and len(cue) == 2 * 80 * 58
    assert not cue.update(ids[:0], xyz[:0]) and not cue.update(ids[:0], xyz[:0])
    assert len(cue) == 2 * 80 * 58  # frames 2 and 3 kept the answer
    obs = np.array([ids[0], ids[-1], ids[0], 4])  # a column point twice, clutter, unknown id
    np.testing.assert_array_equal(cue.select(obs), [ids[0], ids[0]])
    assert cue.update(ids[:0], xyz[:0]) and len(cue) == 0  # the 4th frame re-evaluates


def test_geometric_votes_outvote_one_wrong_label() -> None:
    votes = LabelVotes()  # 6 observations, 60 % and 4 column votes
    ids = np.array([5])
    for _ in range(2):  # the segmenter says slab, geometry says column with weight 2
        votes.update(ids, np.array([int(Label.SLAB)]))
        gained, _ = votes.add_column_votes(ids, 2, np.array([1.0, 2.0]))
    # 6 observations, 4 column votes: 4 >= 0.6 * 6
    np.testing.assert_array_equal(gained, [5])
    assert votes.counts(ids) == (np.array([6]), np.array([4]))
    np.testing.assert_allclose(votes.mean_viewpoint(ids), [[1.0, 2.0]])
    assert votes.majority_labels(ids).tolist() == [int(Label.SLAB)]  # labels untouched
    # with weight 1 the same frames leave it short: 2 of 4 observations
    other = LabelVotes()
    for _ in range(3):
        other.update(ids, np.array([int(Label.SLAB)]))
        other.add_column_votes(ids, 1)
    assert len(other.column_ids()) == 0


def _mapper_run(params: MappingParams, labels_of: dict[str, int]) -> ColumnMapper:
    parts, xyz = scene()
    kind = np.concatenate(
        [np.full(len(p), i) for i, p in enumerate(parts)]
    )  # 0, 1 columns, 2 wall, 3 floor, 4 clutter
    names = ["column", "column", "wall", "floor", "clutter"]
    labels = np.array([labels_of[names[k]] for k in kind], dtype=np.uint8)
    ids = np.arange(len(xyz), dtype=np.int64)
    mapper = ColumnMapper(params)
    for _ in range(12):  # every frame sees every point
        mapper.update(ids, labels, ids, xyz, viewpoint_xy=np.array([2.0, -3.0]))
    mapper.flush()
    return mapper


NONE = int(Label.UNLABELED)


def test_mapper_finds_the_columns_from_geometry_alone_and_not_without_it() -> None:
    unlabelled = dict.fromkeys(["column", "wall", "floor", "clutter"], NONE)
    mapper = _mapper_run(MappingParams(), unlabelled)
    boxes = sorted((c.box for c in mapper.columns()), key=lambda b: float(b.center_xy[0]))
    assert len(boxes) == 2
    for b, x in zip(boxes, (0.0, 4.0)):
        assert math.hypot(b.center_xy[0] - x, b.center_xy[1]) < 0.1
        np.testing.assert_allclose(b.size, [1.0, 1.0], atol=0.1)
        assert b.z_min == pytest.approx(0.1) and b.z_max == pytest.approx(2.95)
    off = MappingParams(geometry=dataclasses.replace(GeometryCueParams(), enabled=False))
    assert _mapper_run(off, unlabelled).columns() == []


def test_mapper_geometry_rescues_columns_the_segmenter_calls_slab() -> None:
    wrong = {"column": int(Label.SLAB), "wall": int(Label.SLAB), "floor": NONE, "clutter": NONE}
    assert len(_mapper_run(MappingParams(), wrong).columns()) == 2
    off = MappingParams(geometry=dataclasses.replace(GeometryCueParams(), enabled=False))
    assert _mapper_run(off, wrong).columns() == []


def test_none_segmenter_labels_nothing() -> None:
    K = CameraIntrinsics.from_hfov(64, 48, math.radians(60))
    frame = RgbdFrame(
        0.0, np.full((48, 64, 3), 200, np.uint8), np.ones((48, 64), np.float32), K, None
    )
    seg = make_segmenter("none")
    assert isinstance(seg, NoSegmenter)
    out = seg.segment(frame)
    assert out.shape == (48, 64) and out.dtype == np.uint8
    assert not out.any()  # every pixel Label.UNLABELED (0), which the votes skip
    votes = LabelVotes()
    votes.update(np.arange(5), out[0, :5])
    assert len(votes) == 0
    with pytest.raises(ValueError, match="takes no options"):
        make_segmenter("none", threads=2)
    with pytest.raises(ValueError, match="'none'"):
        make_segmenter("nope")


def test_far_stray_points_neither_count_nor_size_the_grid() -> None:
    """A few points kilometres away (a depth outlier, a pose jump) would size a 10 cm grid at
    billions of cells; they are left out and the columns come out exactly as without them."""
    parts, xyz = scene()
    strays = np.array([[2000.0, 2000.0, 1.0], [-1500.0, 1800.0, 2.5], [1900.0, -2100.0, 0.5]])
    hit = column_evidence(np.vstack([xyz, strays]))
    assert np.array_equal(hit[: len(xyz)], column_evidence(xyz))
    assert not hit[len(xyz) :].any()
