"""Beliefs on the blackboard: each leaf's registered keys and access, py_trees refusing what a
leaf did not declare, the activity stream of one tick, the generated who-reads/writes table, and
the slotted ``World``."""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path

import py_trees
import pytest
from py_trees.common import Status

from behaviors import MISSION_NODES
from behaviors.base import READ, WRITE, MissionBehaviour
from behaviors.beliefs import BELIEF_KEYS, FACES_KEY, PERCEPTION_KEY, FaceBelief
from behaviors.perception import IsTrackingOk, Perceive
from behaviors.testing import FakeColumn, build, make_world

ROOT = Path(__file__).resolve().parents[2]


def _belief_table():
    spec = importlib.util.spec_from_file_location(
        "belief_table", ROOT / "scripts" / "belief_table.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["belief_table"] = module
    spec.loader.exec_module(module)
    return module


class _ReplacesFaces(MissionBehaviour):
    """Replaces the faces belief (a write through its client) with the access it declares."""

    INPUT_PORTS: dict = {}
    OUTPUT_PORTS: dict = {}

    def update(self) -> Status:
        self.beliefs.set(FACES_KEY, FaceBelief(done={(1, 0)}))
        return Status.SUCCESS


class _ReadsFacesOnly(_ReplacesFaces):
    BELIEFS = {"faces": READ}


class _WritesFaces(_ReplacesFaces):
    BELIEFS = {"faces": WRITE}


class _PeeksAtFaces(MissionBehaviour):
    """Declares perception only, then reads the faces."""

    INPUT_PORTS: dict = {}
    OUTPUT_PORTS: dict = {}
    BELIEFS = {"perception": READ}

    def update(self) -> Status:
        return Status.SUCCESS if self.world.faces.done else Status.FAILURE


def test_every_leaf_registers_the_beliefs_it_declares_with_their_access() -> None:
    make_world()
    metadata = py_trees.blackboard.Blackboard.metadata
    for tag, cls in MISSION_NODES.items():
        node = cls(name=tag)
        declared = dict(getattr(cls, "BELIEFS", {}))
        reads = {BELIEF_KEYS[n] for n, a in declared.items() if a is READ}
        writes = {BELIEF_KEYS[n] for n, a in declared.items() if a is WRITE}
        assert (node.beliefs.read, node.beliefs.write) == (reads, writes), tag
        assert py_trees.blackboard.Blackboard.clients[node.beliefs.unique_identifier] == tag
        for key in reads:
            assert node.beliefs.unique_identifier in metadata[key].read, (tag, key)
        for key in writes:
            assert node.beliefs.unique_identifier in metadata[key].write, (tag, key)


def test_a_leaf_that_writes_a_belief_it_registered_read_fails_with_py_trees_error() -> None:
    wm = make_world()
    node = build(_ReadsFacesOnly)
    with pytest.raises(AttributeError, match="does not have write access to '/mission/faces'"):
        node.tick_once()
    assert not wm.faces.done  # the belief on the blackboard is untouched
    writer = build(_WritesFaces)
    writer.tick_once()
    assert writer.status == Status.SUCCESS
    assert py_trees.blackboard.Blackboard.get(FACES_KEY).done == {(1, 0)}
    last = py_trees.blackboard.Blackboard.activity_stream.data[-1]
    assert (last.client_name, last.key, last.activity_type) == ("_WritesFaces", FACES_KEY, "WRITE")


def test_a_belief_the_leaf_did_not_declare_is_refused_naming_leaf_and_key() -> None:
    make_world()
    node = build(_PeeksAtFaces)
    with pytest.raises(
        AttributeError, match="'_PeeksAtFaces' does not have read/write access to '/mission/faces'"
    ):
        node.tick_once()


def test_an_unknown_belief_name_is_refused_when_the_leaf_is_made() -> None:
    class Typo(MissionBehaviour):
        INPUT_PORTS: dict = {}
        OUTPUT_PORTS: dict = {}
        BELIEFS = {"face": READ}

    with pytest.raises(ValueError, match="Typo.BELIEFS: unknown belief 'face'"):
        Typo()


def test_the_activity_stream_of_one_tick_names_each_leaf_and_its_keys() -> None:
    wm = make_world(columns=[FakeColumn(1, (3.0, 0.0))])
    tree = py_trees.composites.Sequence(
        "s", memory=False, children=[build(Perceive), build(IsTrackingOk)]
    )
    py_trees.blackboard.Blackboard.activity_stream.clear()
    wm.log.tick_index += 1
    tree.tick_once()
    beliefs = set(BELIEF_KEYS.values())
    seen = {
        (a.client_name, a.key, a.activity_type)
        for a in py_trees.blackboard.Blackboard.activity_stream.data
        if a.key in beliefs
    }
    # Perceive is a writer (its gets are ACCESSED); IsTrackingOk reads perception, nothing else
    assert {
        ("Perceive", PERCEPTION_KEY, "ACCESSED"),
        ("Perceive", BELIEF_KEYS["log"], "ACCESSED"),
        ("Perceive", BELIEF_KEYS["costmap"], "ACCESSED"),
        ("IsTrackingOk", PERCEPTION_KEY, "READ"),
    } <= seen
    assert {s for s in seen if s[0] == "IsTrackingOk"} == {("IsTrackingOk", PERCEPTION_KEY, "READ")}
    assert {s[0] for s in seen} == {"Perceive", "IsTrackingOk"}


def test_the_who_reads_and_writes_table_in_the_docs_matches_the_leaves() -> None:
    bt = _belief_table()
    page = ROOT / "docs" / "architecture.md"
    text = page.read_text(encoding="utf-8")
    assert bt.update_text(text, str(page)) == text, (
        "run: .venv/bin/python scripts/belief_table.py --update docs/architecture.md"
    )
    row = next(ln for ln in bt.table().splitlines() if ln.startswith("| `IsTrackingOk` |"))
    assert row == "| `IsTrackingOk` | read |  |  |  |"


def test_the_belief_table_update_replaces_only_its_block() -> None:
    bt = _belief_table()
    text = (
        "# Page\n\nbefore\n\n| leaf | old |\n|---|---|\n| `X` | read |\n\n"
        + bt.FOOTER
        + "\n\nafter\n"
    )
    new = bt.update_text(text)
    assert new.startswith("# Page\n\nbefore\n\n| leaf | `/mission/perception`")
    assert new.endswith(bt.FOOTER + "\n\nafter\n") and "| `X` |" not in new
    with pytest.raises(ValueError, match="notes.md: no belief table"):
        bt.update_text("# nothing here\n", "notes.md")


@pytest.mark.parametrize(
    ("name", "where"),
    [
        ("grid_builder", "services.costmap"),
        ("on_frame", r"services.on_frame \(World.use\(on_frame=...\)\)"),
        ("robot", "services.robot"),
        ("wm", "one of costmap, faces, log, perception, services"),
    ],
)
def test_setting_an_attribute_the_world_does_not_have_fails_loudly(name: str, where: str) -> None:
    wm = make_world()
    with pytest.raises(
        AttributeError, match=f"'World' object has no attribute '{name}': see {where}"
    ):
        setattr(wm, name, object())
    wm.faces = FaceBelief(done={(2, 1)})  # its own fields stay assignable
    assert wm.faces.done == {(2, 1)}
    calls = []
    wm.rebuild_grid = lambda t=None: calls.append(t)  # and its methods can be wrapped
    wm.rebuild_grid(1.0)
    assert calls == [1.0]


def test_the_world_knows_every_service_by_name() -> None:
    from behaviors.services import MissionServices
    from behaviors.world_model import _SERVICE_FIELDS

    assert _SERVICE_FIELDS == {f.name for f in dataclasses.fields(MissionServices)}
