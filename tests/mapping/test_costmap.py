"""The mission's costmap pipeline: point memory and grid rebuilds, on hand-made maps."""

from __future__ import annotations

import numpy as np
import pytest

from mapping.boxes import Box
from mapping.costmap import CostmapParams, MissionCostmap, PointMemory
from mapping.grid import LETHAL_COST


def test_memory_records_and_grows() -> None:
    m = PointMemory()
    m.note_observed(np.array([2, 5, -1]), 3.0)
    assert m.seen_t.size >= 6
    np.testing.assert_array_equal(
        m.seen_times(np.array([2, 5, 0, 99])), [3.0, 3.0, -np.inf, -np.inf]
    )
    np.testing.assert_array_equal(m.recently_seen(np.array([2, 0]), 2.5), [True, False])
    np.testing.assert_array_equal(m.recently_seen(np.array([2]), 3.5), [False])


def test_clears_hold_until_the_point_is_seen_again() -> None:
    m = PointMemory()
    m.note_observed(np.array([0, 1]), 1.0)
    m.add_clear(2.0, 0.0, 0.0, 1.0)
    xyz = np.array([[0.5, 0.0, 0.3], [3.0, 0.0, 0.3]])
    np.testing.assert_array_equal(m.cleared(np.array([0, 1]), xyz), [True, False])
    m.note_observed(np.array([0]), 2.5)  # seen after the clear: back in
    np.testing.assert_array_equal(m.cleared(np.array([0, 1]), xyz), [False, False])


def test_only_the_newest_clears_are_kept() -> None:
    m = PointMemory(max_clears=3)
    for k in range(5):
        m.add_clear(float(k), 0.0, 0.0, 1.0)
    assert [c[0] for c in m.clears] == [2.0, 3.0, 4.0]


def test_obstacles_combine_memory_and_clears() -> None:
    m = PointMemory()
    m.note_observed(np.array([0]), 0.0)
    m.note_observed(np.array([1, 2]), 9.0)
    m.add_clear(8.0, 5.0, 0.0, 0.5)
    ids = np.array([0, 1, 2])
    xyz = np.array([[1.0, 0.0, 0.3], [2.0, 0.0, 0.3], [5.0, 0.0, 0.3]])
    # memory 5 s at t = 10 s: point 0 (seen at 0 s) is out; point 2 was seen after the clear
    np.testing.assert_array_equal(m.obstacles(ids, xyz, 10.0, 5.0), [False, True, True])
    np.testing.assert_array_equal(m.obstacles(ids, xyz, 10.0, np.inf), [True, True, True])


def _lethal(grid, x: float, y: float) -> bool:  # type: ignore[no-untyped-def]
    return bool(grid.cost_at(np.array([x, y])) >= LETHAL_COST)


def test_build_uses_remembered_points_and_boxes() -> None:
    cm = MissionCostmap(robot_radius_m=0.1, params=CostmapParams(memory_s=5.0))
    m = PointMemory()
    m.note_observed(np.array([0]), 9.0)
    m.note_observed(np.array([1]), 0.0)  # forgotten by t = 10 s
    ids = np.array([0, 1])
    xyz = np.array([[2.0, 0.0, 0.5], [2.0, 2.0, 0.5]])
    box = Box(np.array([-2.0, 0.0]), np.array([0.6, 0.6]), 0.0, 0.0, 3.0)
    grid = cm.build(10.0, ids, xyz, m, [box], path_xy=np.array([[0.0, 0.0]]), robot_xy=(0.0, 0.0))
    assert _lethal(grid, 2.0, 0.0)  # a remembered point
    assert _lethal(grid, -2.0, 0.0)  # inside the box
    assert not _lethal(grid, 2.0, 2.0)  # the forgotten point
    assert bool(grid.is_free(np.array([0.0, 0.0])))


def test_observe_adds_free_space_evidence() -> None:
    cm = MissionCostmap()
    cm.observe(np.array([[2.0, 0.0, 0.0]]), np.array([0.0, 0.0, 0.2]))  # a floor point ahead
    assert cm.frames_observed == 1
    assert cm.builder.crossings(np.array([1.0, 0.0])) > 0
    assert cm.builder.crossings(np.array([1.0, 1.0])) == 0
    cm.observe(np.zeros((0, 3)), np.zeros(3))  # nothing tracked: no evidence, no count
    assert cm.frames_observed == 1


@pytest.mark.parametrize("live", [True, False])
def test_live_points_near_the_robot_are_obstacles(live: bool) -> None:
    cm = MissionCostmap(params=CostmapParams(live_obstacles=live, live_range_m=3.0))
    m = PointMemory()
    # ten depth samples stacked in one cell 1.5 m ahead, and ten 5 m ahead (beyond the range)
    near = np.tile([[1.5, 0.0, 0.5]], (10, 1))
    far = np.tile([[5.0, 0.0, 0.5]], (10, 1))
    path = np.array([[0.0, 0.0], [6.0, 0.0]])
    grid = cm.build(
        0.0, np.zeros(0, dtype=np.int64), np.zeros((0, 3)), m, [], path_xy=path,
        robot_xy=(0.0, 0.0), live_xyz=np.vstack([near, far]),
    )  # fmt: skip
    assert _lethal(grid, 1.5, 0.0) is live
    assert not _lethal(grid, 5.0, 0.0)


def test_live_points_near_a_box_are_the_boxes_unless_labelled_otherwise() -> None:
    """A 1 m column box at x 2.5 .. 3.5 and, 0.3 m before its face, two stacks of depth
    samples: the one labelled column is the face seen from a drifted pose (left to the box),
    the one labelled nonstructural is a post beside the face (an obstacle), labelled beam it
    is the box's again; 0.8 m from the face (beyond the 0.5 m margin) a column-labelled stack
    is an obstacle too."""
    from core.labels import Label

    cm = MissionCostmap(params=CostmapParams(live_range_m=3.0, live_box_margin_m=0.5))
    box = Box(np.array([3.0, 0.0]), np.array([1.0, 1.0]), 0.0, 0.0, 3.0)
    face = np.tile([[2.2, 0.2, 0.5]], (10, 1))
    post = np.tile([[2.2, -0.2, 0.5]], (10, 1))
    far = np.tile([[1.7, 0.0, 0.5]], (10, 1))
    labels = np.repeat([Label.COLUMN, Label.NONSTRUCTURAL, Label.COLUMN], 10).astype(np.uint8)
    live = np.vstack([face, post, far])
    args = (0.0, np.zeros(0, dtype=np.int64), np.zeros((0, 3)), PointMemory(), [box])
    kw = {"path_xy": np.array([[0.0, 0.0]]), "robot_xy": (0.0, 0.0), "live_xyz": live}
    grid = cm.build(*args, **kw, live_labels=labels)
    assert not _lethal(grid, 2.2, 0.2) and _lethal(grid, 2.2, -0.2) and _lethal(grid, 1.7, 0.0)
    beam = labels.copy()
    beam[10:20] = Label.BEAM  # a low beam over the column is the structure it carries
    assert not _lethal(cm.build(*args, **kw, live_labels=beam), 2.2, -0.2)
    grid = cm.build(*args, **kw)  # without labels: every sample may be the column's
    assert not _lethal(grid, 2.2, 0.2) and not _lethal(grid, 2.2, -0.2)
    assert _lethal(grid, 1.7, 0.0)
