"""Label votes on map points: thresholds, unlabelled pixels, culling, viewpoints."""

import numpy as np
import pytest

from core.labels import Label
from mapping.votes import LabelVotes, VoteParams

COL, SLAB, NONE = int(Label.COLUMN), int(Label.SLAB), int(Label.UNLABELED)


def test_point_becomes_column_after_six_votes_with_ratio():
    votes = LabelVotes()  # 6 observations, 60 % column, at least 4 column votes
    ids = np.array([7])
    for _ in range(5):
        gained, lost = votes.update(ids, np.array([COL]))
        assert len(gained) == 0
    gained, _ = votes.update(ids, np.array([COL]))
    np.testing.assert_array_equal(gained, [7])
    np.testing.assert_array_equal(votes.column_ids(), [7])
    # 6 column of 6; four slab votes give 6/10 = 0.6: still column; a fifth gives 6/11 < 0.6.
    for _ in range(4):
        _, lost = votes.update(ids, np.array([SLAB]))
        assert len(lost) == 0
    _, lost = votes.update(ids, np.array([SLAB]))
    np.testing.assert_array_equal(lost, [7])
    assert votes.counts(ids) == (np.array([11]), np.array([6]))


def test_ratio_and_floor_hand_computed():
    votes = LabelVotes(VoteParams(min_observations=6, min_column_ratio=0.5, min_column_votes=4))
    # Point 1: 3 column of 6 (ratio 0.5 but fewer than 4 votes) -> no; point 2: 4 of 6 -> yes.
    for lab1, lab2 in [(COL, COL)] * 3 + [(SLAB, COL)] + [(SLAB, SLAB)] * 2:
        votes.update(np.array([1, 2]), np.array([lab1, lab2]))
    np.testing.assert_array_equal(votes.column_ids(), [2])


def test_unlabelled_pixels_do_not_vote_and_duplicates_vote_once():
    votes = LabelVotes()
    votes.update(np.array([3, 3, 4]), np.array([COL, COL, NONE]))
    n_obs, n_col = votes.counts(np.array([3, 4, 99]))
    np.testing.assert_array_equal(n_obs, [1, 0, 0])
    np.testing.assert_array_equal(n_col, [1, 0, 0])


def test_culled_points_leave_the_table():
    votes = LabelVotes(VoteParams(min_observations=1, min_column_votes=1))
    votes.update(np.array([0, 5, 9]), np.array([COL, COL, SLAB]))
    was_col = votes.remove(np.array([5, 9, 1234]))
    np.testing.assert_array_equal(was_col, [5])
    np.testing.assert_array_equal(votes.column_ids(), [0])
    assert votes.counts(np.array([5]))[0][0] == 0


def test_mean_viewpoint():
    votes = LabelVotes()
    votes.update(np.array([2]), np.array([COL]), viewpoint_xy=np.array([1.0, 0.0]))
    votes.update(np.array([2]), np.array([COL]), viewpoint_xy=np.array([3.0, 2.0]))
    votes.update(np.array([2]), np.array([COL]))  # no viewpoint: not averaged
    np.testing.assert_allclose(
        votes.mean_viewpoint(np.array([2, 8])), [[2.0, 1.0], [np.nan, np.nan]]
    )


def test_empty_frames_and_bad_input():
    votes = LabelVotes()
    gained, lost = votes.update(np.zeros(0, np.int64), np.zeros(0, np.uint8))
    assert len(gained) == 0 and len(lost) == 0 and len(votes.column_ids()) == 0
    assert len(votes.remove(np.array([1, 2]))) == 0
    with pytest.raises(ValueError, match="ids"):
        votes.update(np.array([1, 2]), np.array([COL]))
    with pytest.raises(ValueError, match="point ids"):
        votes.update(np.array([-1]), np.array([COL]))


def test_large_ids_and_many_points_scale():
    votes = LabelVotes(VoteParams(min_observations=1, min_column_votes=1))
    ids = np.arange(0, 500_000, 10)
    votes.update(ids, np.full(len(ids), COL))
    assert len(votes) == 50_000
    np.testing.assert_array_equal(votes.column_ids(), ids)


def test_majority_label_per_point():
    """The map exports' per-point label: the label most votes gave, ties to the lower id,
    0 without votes; a removed point forgets its tally."""
    votes = LabelVotes()
    slab, beam = 2, 3
    for labels in ([COL, slab, 0], [COL, slab, 0], [slab, beam, 0], [COL, beam, 0]):
        votes.update(np.array([1, 2, 3]), np.array(labels))
    # point 1: 3 column, 1 slab; point 2: 2 slab, 2 beam (tie -> slab); point 3: unlabelled only
    np.testing.assert_array_equal(votes.majority_labels(np.array([1, 2, 3, 99])), [COL, slab, 0, 0])
    votes.remove(np.array([1]))
    assert votes.majority_labels(np.array([1]))[0] == 0
