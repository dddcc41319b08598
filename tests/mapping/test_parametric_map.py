"""Parametric map: plausibility checks, the update rule, faces_done, duplicates, map.json."""

import json

import numpy as np
import pytest

from mapping.boxes import Box
from mapping.parametric_map import (
    MapEvent,
    MapParams,
    ParametricMap,
    footprint_gap,
    reject_reason,
    significant_change,
)


def _box(x=0.0, y=0.0, w=1.0, d=1.0, yaw=0.0, z_min=0.0, z_max=3.0, n=500, side=0.95):
    return Box(
        np.array([x, y]), np.array([w, d]), yaw, z_min, z_max, n_points=n, side_fraction=side
    )


@pytest.mark.parametrize(
    "box, reason",
    [
        (_box(n=10), "too_few_points"),
        (_box(w=0.1), "too_small"),
        (_box(w=6.0), "too_big"),
        (_box(z_max=0.3), "too_low"),
        (_box(z_min=2.0, z_max=4.0), "floating"),
        (_box(side=0.2), "not_vertical"),
        (_box(), None),
    ],
)
def test_reject_reasons(box, reason):
    assert reject_reason(box, MapParams()) == reason


def test_footprint_gap_hand_computed():
    a = _box()
    assert footprint_gap(a, _box(x=3.0)) == pytest.approx(2.0)  # 0.5 .. 2.5
    assert footprint_gap(a, _box(x=0.8)) == 0.0  # overlap
    # Rotated 45 deg at x = 2: its nearest corner is at 2 - sqrt(0.5) = 1.2929 -> gap 0.7929.
    assert footprint_gap(a, _box(x=2.0, yaw=np.pi / 4)) == pytest.approx(2 - np.sqrt(0.5) - 0.5)


def test_update_rule_size_yaw_and_centre():
    p = MapParams()
    old = _box()
    assert not significant_change(old, _box(w=1.05), p)  # 5 % < 10 %
    assert significant_change(old, _box(w=1.15), p)
    assert not significant_change(old, _box(yaw=np.deg2rad(10)), p)
    assert significant_change(old, _box(yaw=np.deg2rad(20)), p)
    assert significant_change(old, _box(x=0.2), p)


def test_offer_adds_updates_and_refines():
    m = ParametricMap()
    assert not m.offer(1, _box(n=10))  # too few points: not added yet
    assert m.offer(1, _box(w=0.9, n=100))
    assert not m.offer(1, _box(w=0.95, n=110))  # small change, few more points: kept
    assert m.get(1).box.size[0] == pytest.approx(0.9)
    assert m.offer(1, _box(w=0.97, n=130))  # 1.3 x the points: refined quietly
    assert m.get(1).box.size[0] == pytest.approx(0.97)
    assert m.offer(1, _box(w=1.2, n=130))  # > 10 %: replaced
    assert m.get(1).n_points == 130


def test_faces_done_survive_a_refit_turned_by_90_degrees():
    m = ParametricMap()
    m.offer(4, _box(w=1.2, d=0.8, yaw=0.0))
    m.mark_face_done(4, 0)  # the +x face, centre (0.6, 0)
    before = m.get(4).box.face_center(0)
    # The same column refitted with its axes turned: yaw 90 deg, size swapped, more points.
    m.offer(4, _box(w=0.8, d=1.3, yaw=np.pi / 2, n=1000))
    e = m.get(4)
    assert e.faces_done == frozenset({0})
    assert e.box.yaw_rad == pytest.approx(0.0)
    np.testing.assert_allclose(e.box.size, [1.3, 0.8])
    np.testing.assert_allclose(e.box.face_center(0), before + [0.05, 0.0], atol=1e-9)
    with pytest.raises(ValueError, match="face"):
        m.mark_face_done(4, 7)
    with pytest.raises(KeyError):
        m.mark_face_done(99, 0)


def test_false_positive_exposed_by_more_views_is_removed():
    m = ParametricMap(MapParams(remove_after=1))
    m.offer(2, _box(n=300))
    assert m.offer(2, _box(z_min=1.5, z_max=3.0))  # now floating: gone
    assert 2 not in m
    assert m.events_since(0) == [("added", 2, "300 points"), ("removed", 2, "floating")]
    m.offer(3, _box(n=300))
    m.mark_face_done(3, 1)
    assert not m.offer(3, _box(z_min=1.5, z_max=3.0))  # inspected columns stay
    assert 3 in m
    assert m.events_since(m.n_events - 1) == [("added", 3, "300 points")]


def test_a_well_seen_column_survives_an_occlusion_that_shrinks_its_refits():
    # the fault benchmark's walker stood in front of an 843-point column; its instance shrank
    # to a sliver and three "too_small" refits in a row used to erase the column
    m = ParametricMap()  # keep_points = 400
    m.offer(6, _box(n=843))
    for _ in range(10):
        assert not m.offer(6, _box(w=0.1, n=120))
    assert m.get(6).box.size[0] == pytest.approx(1.0) and m.get(6).n_points == 843
    m.offer(7, _box(x=5.0, n=399))  # one point short of well seen: removable
    for _ in range(2):
        assert not m.offer(7, _box(x=5.0, w=0.1, n=120))
    assert m.offer(7, _box(x=5.0, w=0.1, n=120)) and 7 not in m


def test_one_bad_refit_does_not_erase_a_column_only_a_run_of_them_does():
    m = ParametricMap()  # remove_after = 3
    m.offer(5, _box(w=1.0, n=300))
    assert not m.offer(5, _box(w=6.0))  # too big once: the stored box stays
    assert not m.offer(5, _box(w=6.0))
    assert m.get(5).box.size[0] == pytest.approx(1.0) and m.get(5).strikes == 2
    m.offer(5, _box(w=1.02, n=300))  # plausible again: the count starts over
    assert m.get(5).strikes == 0
    for _ in range(2):
        assert not m.offer(5, _box(w=6.0))
    assert m.offer(5, _box(w=6.0)) and 5 not in m  # three in a row: a false positive


def test_duplicates_and_absorb_maps_faces_through_the_turn():
    m = ParametricMap()
    m.offer(1, _box())
    m.offer(2, _box(x=1.1, yaw=np.pi / 2))  # 0.1 m away: a duplicate
    m.offer(3, _box(x=5.0))
    m.mark_face_done(1, 0)
    m.mark_face_done(2, 0)  # face 0 of a box turned +90 deg is face 1 of box 1
    assert m.duplicates() == [(1, 2)]
    m.absorb(1, 2)
    assert [e.id for e in m.columns()] == [1, 3]
    assert m.get(1).faces_done == frozenset({0, 1})


def test_a_thin_sparse_sliver_beside_a_well_seen_column_is_its_copy():
    # viaduct_6 under SLAM drift: one face mapped 0.4 m before the column itself; the sliver is
    # the older id, yet the well-seen column is the one kept
    m = ParametricMap()
    m.offer(7, _box(x=-0.88, w=0.24, d=0.87, n=107))  # footprint ends 0.26 m before the column
    m.offer(8, _box(n=8601))
    assert footprint_gap(m.get(7).box, m.get(8).box) == pytest.approx(0.26)
    assert m.duplicates() == [(8, 7)]
    m.absorb(8, 7)
    assert [e.id for e in m.columns()] == [8]


@pytest.mark.parametrize(
    "sliver",
    [
        _box(x=-0.88, w=0.24, d=0.87, n=4000),  # well seen itself: a column of its own
        _box(x=-1.05, w=0.6, d=0.87, n=107),  # not thin
        _box(x=-1.3, w=0.24, d=0.87, n=107),  # 0.68 m away
    ],
)
def test_what_is_not_a_satellite(sliver):
    m = ParametricMap()
    m.offer(7, sliver)
    m.offer(8, _box(n=8601))
    assert m.duplicates() == []


def test_an_inspected_sliver_is_not_absorbed_as_a_satellite():
    m = ParametricMap()
    m.offer(7, _box(x=-0.88, w=0.24, d=0.87, n=107))
    m.offer(8, _box(n=8601))
    m.mark_face_done(7, 1)
    assert m.duplicates() == []


def test_to_json_contract():
    m = ParametricMap()
    m.offer(7, _box(x=1.23456, y=-2.0, w=1.2, d=0.8, yaw=0.1, z_max=3.5, n=321))
    m.mark_face_done(7, 2)
    assert m.to_json() == {
        "columns": [
            {
                "id": 7,
                "center": [1.2346, -2.0],
                "size": [1.2, 0.8],
                "yaw": 0.1,
                "shape": "box",
                "height": 3.5,
                "n_points": 321,
                "faces_done": [2],
            }
        ]
    }


def test_entry_face_geometry():
    m = ParametricMap()
    m.offer(1, _box(x=1.0, y=1.0, w=2.0, d=1.0))
    e = m.get(1)
    np.testing.assert_allclose(e.face_centers(), [[2.0, 1.0], [1.0, 1.5], [0.0, 1.0], [1.0, 0.5]])
    np.testing.assert_allclose(e.face_normals(), [[1, 0], [0, 1], [-1, 0], [0, -1]], atol=1e-12)


def test_a_partial_view_refit_does_not_overwrite_a_measured_box():
    m = ParametricMap()
    m.offer(3, _box(w=1.0, d=1.0, n=800))
    partial = Box(
        np.array([0.2, 0.0]), np.array([1.9, 1.9]), 0.0, 0.0, 3.0, 900, (True, False), 0.95
    )
    assert not m.offer(3, partial)  # square-filled from one face: the measured box stays
    np.testing.assert_allclose(m.get(3).box.size, [1.0, 1.0])
    m.offer(
        4, Box(np.array([5.0, 0.0]), np.array([1.0, 1.0]), 0.0, 0.0, 3.0, 300, (True, False), 0.95)
    )
    assert m.offer(4, _box(x=5.0, w=1.2, d=1.0, n=400))  # a measured refit replaces a partial box
    assert all(m.get(4).box.observed)


def test_events_are_map_event_members_that_read_as_the_plain_words():
    m = ParametricMap(MapParams(remove_after=1, merge_gap_m=0.25))
    m.offer(1, _box(n=300))
    m.offer(2, _box(x=1.1, n=300))  # 0.1 m from column 1: a duplicate
    for kept, absorbed in m.duplicates():
        m.absorb(kept, absorbed)
    m.remove(1, "operator")
    kinds = [e[0] for e in m.events_since(0)]
    assert kinds == [MapEvent.ADDED, MapEvent.ADDED, MapEvent.MERGED, MapEvent.REMOVED]
    assert all(type(k) is MapEvent for k in kinds)
    # what the timeline and the benchmarks' JSON write is unchanged
    assert (
        json.dumps(m.events_since(2)) == '[["merged", 1, "absorbed 2"], ["removed", 1, "operator"]]'
    )
    assert f"{MapEvent.REMOVED}" == "removed"
