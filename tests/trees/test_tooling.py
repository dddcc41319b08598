"""Tree tooling: the include search path (a shipped tree copied anywhere still loads), the node
catalogue and Groot2 model (every shipped tree's embedded model agrees with the registry),
``bridge-inspect tree nodes / check``, and the node list in docs/trees.md."""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import ClassVar

import pytest

from behaviors import NODES
from behaviors.base import port
from behaviors.motion import Wait
from executive.cli import main
from trees.loader import TREES_DIR, TreeError, check_tree, load_tree, shipped_trees
from trees.nodes import (
    as_markdown,
    catalogue,
    embed_model,
    embedded_model,
    file_model,
    model_block,
)

DOCS = Path(__file__).resolve().parents[2] / "docs" / "trees.md"
TREE_FILES = sorted(TREES_DIR.glob("*.xml"))


# --- include search path --------------------------------------------------------------------------
def test_a_copied_shipped_tree_loads_and_its_includes_resolve_from_the_shipped_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("BRIDGE_INSPECT_TREE_PATH", raising=False)
    mine = tmp_path / "my.xml"
    shutil.copy(TREES_DIR / "inspect_columns.xml", mine)
    assert not (tmp_path / "recoveries.xml").exists()
    t = load_tree(mine)
    assert t.includes == [TREES_DIR / "recoveries.xml", TREES_DIR / "align.xml"]
    spin = next(
        n
        for n in t.root.iterate()
        if n.name.endswith("NavRecovery.ByCause.GoalUsable.NavRecoveries.ClearAndLook.Spin")
    )
    assert Path(t.node_lines[spin.name][0]) == TREES_DIR / "recoveries.xml"


def test_include_search_order_is_own_folder_then_env_path_then_shipped(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    mine = tmp_path / "trees" / "my.xml"
    lib = tmp_path / "lib"
    mine.parent.mkdir()
    lib.mkdir()
    shutil.copy(TREES_DIR / "inspect_one_column.xml", mine)
    # a library copy on BRIDGE_INSPECT_TREE_PATH wins over the shipped one
    shutil.copy(TREES_DIR / "recoveries.xml", lib / "recoveries.xml")
    monkeypatch.setenv("BRIDGE_INSPECT_TREE_PATH", f"{tmp_path / 'nowhere'}:{lib}")
    assert load_tree(mine).includes == [lib / "recoveries.xml", TREES_DIR / "align.xml"]
    # ... and a file beside the including one wins over both
    shutil.copy(TREES_DIR / "recoveries.xml", mine.parent / "recoveries.xml")
    assert load_tree(mine).includes == [mine.parent / "recoveries.xml", TREES_DIR / "align.xml"]
    # a bare name resolves on the path too
    monkeypatch.setenv("BRIDGE_INSPECT_TREE_PATH", str(mine.parent))
    assert load_tree("my").path == mine.parent / "my.xml"
    text = mine.read_text().replace("recoveries.xml", "missing.xml")
    mine.write_text(text)
    with pytest.raises(
        TreeError, match=r"my.xml:5: <include>: included file not found: missing.xml \(searched: "
    ):
        load_tree(mine)


# --- the catalogue and the Groot2 model -----------------------------------------------------------
def test_catalogue_lists_every_registered_node_with_its_ports() -> None:
    docs = {d.tag: d for d in catalogue(NODES)}
    assert set(docs) == set(NODES)
    cap = {p.name: p for p in docs["CaptureImages"].ports}
    assert {"settle_s", "standoff_m", "count", "target"} <= set(cap)  # the README's list missed two
    assert (cap["count"].type_name, cap["count"].default, cap["count"].range_text) == (
        "int",
        "3",
        ">= 1",
    )
    assert cap["target"].required and docs["SelectTarget"].ports[-1].direction == "output"
    assert (
        docs["IsTrackingOk"].category == "Condition" and docs["RecoveryNode"].category == "Control"
    )
    assert [p.name for p in docs["RecoveryNode"].ports] == ["number_of_retries"]


@pytest.mark.parametrize("path", TREE_FILES, ids=lambda p: p.name)
def test_every_shipped_tree_carries_the_model_the_registry_gives(path: Path) -> None:
    expected = model_block(file_model(path, NODES))
    assert embedded_model(path.read_text()) == expected, (
        f"{path.name}: regenerate with `bridge-inspect tree nodes --embed trees/*.xml`"
    )


class WaitWithJitter(Wait):
    """The shipped Wait with one more port, as a port change would look."""

    INPUT_PORTS: ClassVar[dict] = {**Wait.INPUT_PORTS, "jitter_s": port(float, 0.0, "noise")}


def test_a_port_change_without_regenerating_is_caught(tmp_path: Path) -> None:
    path = TREES_DIR / "recoveries.xml"
    changed = {**NODES, "Wait": WaitWithJitter}
    assert embedded_model(path.read_text()) != model_block(file_model(path, changed))
    copy = tmp_path / "recoveries.xml"
    shutil.copy(path, copy)
    assert embed_model(copy, changed) and not embed_model(copy, changed)  # idempotent
    assert 'name="jitter_s"' in copy.read_text()
    assert check_tree(copy, registry=changed).ok  # the rewritten file still loads


def test_groot_model_parses_and_lists_every_custom_node(tmp_path: Path) -> None:
    out = tmp_path / "nodes.xml"
    assert main(["tree", "nodes", "--groot", str(out)]) == 0
    model = ET.parse(out).getroot().find("TreeNodesModel")
    assert model is not None
    ids = {el.get("ID"): el for el in model}
    custom = {d.tag for d in catalogue(NODES) if not d.builtin and not d.alias_of}
    assert set(ids) == custom and "Sequence" not in ids
    advance = ids["AdvanceUntilColumnFound"]
    assert advance.tag == "Action"
    speed = next(p for p in advance if p.get("name") == "speed_mps")
    assert (speed.tag, speed.get("type"), speed.get("default")) == ("input_port", "double", "0.15")
    assert main(["tree", "nodes", "--groot", str(out), "--all"]) == 0
    model_all = ET.parse(out).getroot().find("TreeNodesModel")
    assert model_all is not None and {el.get("ID") for el in model_all} == set(NODES)


# --- the commands ---------------------------------------------------------------------------------
def test_tree_check_reports_every_problem_and_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["tree", "check", *shipped_trees(), str(TREES_DIR / "recoveries.xml")]) == 0
    assert capsys.readouterr().out.count(": ok (") == len(shipped_trees()) + 1
    bad = tmp_path / "bad.xml"
    bad.write_text("""<root BTCPP_format="4" main_tree_to_execute="M">
  <BehaviorTree ID="M">
    <Sequence>
      <Percieve/>
      <Spin spin_dist="fast"/>
      <NavigateTo target="{goal}"/>
      <Wait wait_duration="nan"/>
    </Sequence>
  </BehaviorTree>
</root>""")
    assert main(["tree", "check", str(bad)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert [e.split(": ", 1)[0] for e in err[:4]] == [f"{bad}:{n}" for n in (4, 5, 7, 6)]
    assert "unknown node 'Percieve'" in err[0] and 'spin_dist="fast" is not a float' in err[1]
    assert "expected a finite number, got 'nan'" in err[2]
    assert "reads blackboard key '/goal', which no node writes" in err[3]
    assert err[4] == f"{bad}: 4 problem(s)"


def test_tree_check_warns_when_a_key_is_read_before_any_node_writes_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "order.xml"
    f.write_text("""<root BTCPP_format="4">
  <BehaviorTree ID="M">
    <Sequence>
      <NavigateTo target="{t}"/>
      <SelectTarget target="{t}"/>
    </Sequence>
  </BehaviorTree>
</root>""")
    assert main(["tree", "check", str(f)]) == 0
    err = capsys.readouterr().err
    assert (
        f"warning: {f}:4: <NavigateTo>: port 'target' reads '/t' before any node writes it" in err
    )
    assert "first written by <SelectTarget> at line 5" in err


def test_tree_nodes_text_and_the_docs_node_list_agree_with_the_registry(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["tree", "nodes"]) == 0
    text = capsys.readouterr().out
    for tag in NODES:
        assert f"\n{tag} (" in "\n" + text
    assert "settle_s: double = 0.3  [>= 0]" in text
    doc = DOCS.read_text()
    begin, end = "<!-- nodes:begin -->\n", "<!-- nodes:end -->"
    assert (
        doc[doc.index(begin) + len(begin) : doc.index(end)].strip()
        == as_markdown(catalogue(NODES)).strip()
    ), "regenerate the node list: bridge-inspect tree nodes --markdown"
