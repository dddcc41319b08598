"""ColumnMapper facade on synthetic surveys: columns found, stable ids, faces_done, robustness."""

import numpy as np
import pytest

from mapping import ColumnMapper, MappingParams
from mapping.parametric_map import MapEvent
from mapping.synthetic import SyntheticSurvey, TrueColumn

COLUMNS = [TrueColumn(2.0, -1.5, 1.0, 0.8, 0.2), TrueColumn(2.0, 1.5, 0.7, 0.7, -0.4)]


def _survey(seed=0, n_frames=240):
    t = np.linspace(0.0, 2 * np.pi, n_frames)
    path = np.column_stack([2.0 + 3.5 * np.cos(t), 4.0 * np.sin(t)])
    return SyntheticSurvey(COLUMNS, path, n_background=3000, seed=seed)


def _run(survey, mapper, order=None, with_viewpoint=True):
    ids, xyz = survey.ids, survey.xyz
    if order is not None:
        ids, xyz = ids[order], xyz[order]
    history = []
    for i in range(len(survey.path_xy)):
        obs, labels, vp = survey.frame(i)
        mapper.update(obs, labels, ids, xyz, viewpoint_xy=vp if with_viewpoint else None)
        history.append({e.id: e.box.center_xy.copy() for e in mapper.columns()})
    mapper.flush()
    return history


def _match(entry, cols):
    d = [np.hypot(entry.box.center_xy[0] - c.x, entry.box.center_xy[1] - c.y) for c in cols]
    return cols[int(np.argmin(d))], min(d)


@pytest.fixture(scope="module")
def surveyed():
    survey = _survey()
    mapper = ColumnMapper()
    history = _run(survey, mapper)
    return survey, mapper, history


def test_every_column_found_once_with_centimetre_boxes(surveyed):
    _, mapper, _ = surveyed
    cols = mapper.columns()
    assert len(cols) == 2
    seen = set()
    for e in cols:
        true, dist = _match(e, COLUMNS)
        seen.add(true)
        box = e.box.aligned_to(true.yaw_rad)
        assert dist < 0.03
        np.testing.assert_allclose(box.size, [true.width, true.depth], rtol=0.05)
        assert abs(np.rad2deg(box.yaw_rad - true.yaw_rad)) < 2.0
    assert len(seen) == 2


def test_ids_are_stable_once_assigned(surveyed):
    _, mapper, history = surveyed
    final = {e.id for e in mapper.columns()}
    first_seen = {}
    for i, snap in enumerate(history):
        for cid in snap:
            first_seen.setdefault(cid, i)
    # Every final id, once it appeared, is present in every later snapshot.
    for cid in final:
        assert all(cid in snap for snap in history[first_seen[cid] :])


def test_faces_done_survive_updates_and_goals():
    survey = _survey(seed=1)
    mapper = ColumnMapper()
    for i in range(120):
        obs, labels, vp = survey.frame(i)
        mapper.update(obs, labels, survey.ids, survey.xyz, viewpoint_xy=vp)
    assert mapper.columns(), "a column after half the survey"
    cid = mapper.columns()[0].id
    mapper.mark_face_done(cid, 2)
    for i in range(120, 240):
        obs, labels, vp = survey.frame(i)
        mapper.update(obs, labels, survey.ids, survey.xyz, viewpoint_xy=vp)
    mapper.flush()
    entry = {e.id: e for e in mapper.columns()}[cid]
    assert 2 in entry.faces_done
    goals = mapper.face_goals(cid, standoff_m=1.0)
    assert len(goals) == 4 and all(g.valid for g in goals)
    for g in goals:
        assert np.hypot(g.x - g.face_center_xy[0], g.y - g.face_center_xy[1]) == pytest.approx(1.0)
    js = mapper.to_json()
    assert {c["id"] for c in js["columns"]} == {e.id for e in mapper.columns()}
    assert set(js["columns"][0]) == {
        "id",
        "center",
        "size",
        "shape",
        "yaw",
        "height",
        "n_points",
        "faces_done",
    }


def test_unsorted_map_and_no_viewpoint():
    survey = _survey(seed=2)
    order = np.random.default_rng(0).permutation(len(survey.ids))
    mapper = ColumnMapper()
    _run(survey, mapper, order=order, with_viewpoint=False)
    assert len(mapper.columns()) == 2
    assert len(mapper.column_point_xyz()) > 500


def test_degenerate_frames_do_not_crash():
    mapper = ColumnMapper(MappingParams(refresh_min_new_points=1, refresh_min_interval=1))
    empty_i, empty_l = np.zeros(0, np.int64), np.zeros(0, np.uint8)
    assert not mapper.update(empty_i, empty_l, empty_i, np.zeros((0, 3)))
    ids = np.arange(50)
    nan_xyz = np.full((50, 3), np.nan)
    for _ in range(10):
        mapper.update(ids, np.full(50, 4, np.uint8), ids, nan_xyz)
    line = np.column_stack([np.zeros(50), np.zeros(50), np.linspace(0, 3, 50)])
    for _ in range(10):
        mapper.update(ids, np.full(50, 4, np.uint8), ids, line, culled_ids=np.array([3, 1000]))
    mapper.flush()
    assert mapper.columns() == []
    assert mapper.to_json() == {"columns": []}


def test_culled_column_is_dropped():
    survey = _survey(seed=3)
    mapper = ColumnMapper()
    _run(survey, mapper)
    assert len(mapper.columns()) == 2
    col_ids = mapper.votes.column_ids()
    keep = ~np.isin(survey.ids, col_ids)
    for _ in range(mapper.params.drop_after_refreshes):
        mapper.update(
            np.zeros(0, np.int64),
            np.zeros(0, np.uint8),
            survey.ids[keep],
            survey.xyz[keep],
            culled_ids=col_ids,
        )
        mapper.refresh()
    assert mapper.columns() == []


def test_a_merged_duplicate_split_out_again_goes_straight_back_to_its_column():
    # viaduct_12: a drifted copy of a face, 0.45 m in front of it, clustered apart from its
    # column on every full recluster, was "found" as a new column and absorbed again (its
    # square-filled box overlaps the column) every 10 s; now its points go back at once
    from mapping.synthetic import sample_column

    rng = np.random.default_rng(2)
    col = TrueColumn(0.0, 0.0, 1.0, 1.0, 0.0)
    body = sample_column(col, [0, 1, 2, 3], rng, density_per_m2=120.0, noise_m=0.005)
    copy = sample_column(col, [0], rng, density_per_m2=60.0, noise_m=0.005) + [0.45, 0.0, 0.0]
    xyz = np.concatenate([body, copy])
    ids = np.arange(len(xyz), dtype=np.int64)
    labels = np.full(len(ids), 4, dtype=np.uint8)  # column
    mapper = ColumnMapper(MappingParams(full_recluster_every=1))
    for _ in range(12):
        mapper.update(ids, labels, ids, xyz, viewpoint_xy=np.array([3.0, 0.0]))
    mapper.flush()
    merges = [e for e in mapper.map.events if e[0] is MapEvent.MERGED]
    assert len(mapper.columns()) == 1 and len(merges) == 1  # the copy was found and merged once
    n_events = mapper.map.n_events
    for _ in range(5):
        mapper.refresh(full=True)
        mapper.flush()
    assert mapper.map.events_since(n_events) == []  # no more "added" / "merged" churn
    assert len(mapper.columns()) == 1
