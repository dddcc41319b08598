"""The tree loader: shipped trees build; every bad-input class gives one line naming file, line
and node; subtree port remapping; a user's own node in the registry; fuzzed truncations."""

from __future__ import annotations

from pathlib import Path

import py_trees
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from py_trees.common import Status

from behaviors import NODES
from behaviors.base import READ, MissionBehaviour, port, setup_tree
from behaviors.control import RecoveryNode, RoundRobin
from trees.loader import TREES_DIR, TreeError, load_tree, load_tree_string, shipped_trees

LEAF_TREE = """<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="Seq">
{body}
    </Sequence>
  </BehaviorTree>
</root>"""


def tree_with(body: str) -> str:
    return LEAF_TREE.format(body=body)


@pytest.mark.parametrize(
    "name", ["inspect_columns", "inspect_columns_tour", "inspect_one_column", "lab_scale"]
)
def test_shipped_trees_build_with_recovery_subtrees(name: str) -> None:
    t = load_tree(name)
    kinds = {type(n).__name__ for n in t.root.iterate()}
    assert {
        "RecoveryNode",
        "RoundRobin",
        "Spin",
        "BackUp",
        "Wait",
        "ClearCostmap",
        "NavigateTo",
        "CaptureImages",
    } <= kinds
    assert t.main_tree_id and name in shipped_trees()
    nav = next(n for n in t.root.iterate() if type(n).__name__ == "NavigateTo")
    file, line = t.node_lines[nav.name]
    assert (
        Path(file).name == f"{name}.xml"
        and "<NavigateTo" in Path(file).read_text().splitlines()[line - 1]
    )


def test_node_names_and_lines_of_included_subtrees() -> None:
    t = load_tree("inspect_columns")
    spin = next(n for n in t.root.iterate() if isinstance(n, NODES["Spin"]) and "Nav" in n.name)
    file, line = t.node_lines[spin.name]
    assert Path(file).name == "recoveries.xml"
    assert "<Spin" in (TREES_DIR / "recoveries.xml").read_text().splitlines()[line - 1]
    assert "3" in t.where(spin) or ":" in t.where(spin)


def test_control_node_arguments_are_converted() -> None:
    t = load_tree("inspect_columns")
    rec = [n for n in t.root.iterate() if isinstance(n, RecoveryNode)]
    assert sorted(r.number_of_retries for r in rec) == [4, 6]
    assert any(isinstance(n, RoundRobin) for n in t.root.iterate())


@pytest.mark.parametrize(
    ("xml", "line", "needle"),
    [
        (
            '<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Sequence>\n<Perceive/>\n</BehaviorTree></root>',
            5,
            "malformed XML",
        ),
        (
            '<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Sequence>\n<Perceive/>',
            4,
            "malformed XML: no element found",
        ),
        (tree_with('      <Percieve name="P"/>'), 4, "unknown node 'Percieve'"),
        (tree_with('      <SelectTarget target="{t}" ordr="paper"/>'), 4, "unknown port 'ordr'"),
        (tree_with("      <NavigateTo/>"), 4, "missing required port 'target'"),
        (tree_with("      <SelectTarget/>"), 4, "missing output port 'target'"),
        (
            tree_with(
                '      <CaptureImages target="{target}" count="three"/>\n      <SelectTarget target="{target}"/>'
            ),
            4,
            "is not a int",
        ),
        (
            tree_with(
                '      <RecoveryNode number_of_retries="x"><Perceive/><Perceive/></RecoveryNode>'
            ),
            4,
            "is not a int",
        ),
        (
            tree_with('      <NavigateTo target="{goal}"/>'),
            4,
            "reads blackboard key '/goal', which no node writes",
        ),
        (tree_with("      <RecoveryNode><Perceive/></RecoveryNode>"), 4, "exactly 2 children"),
        (tree_with("      <Perceive><Perceive/></Perceive>"), 4, "is a leaf"),
        (tree_with('      <SubTree ID="Nope"/>'), 4, "unknown subtree ID 'Nope'"),
        (tree_with('      <Spin spin_dist="{a"/>'), 4, "not a valid {key} reference"),
        (tree_with('      <Perceive name="A"/>\n      <Perceive name="A"/>'), 5, "same name 'A'"),
        (
            '<root BTCPP_format="3"><BehaviorTree ID="M"><Perceive/></BehaviorTree></root>',
            1,
            "BTCPP_format",
        ),
        (
            '<root BTCPP_format="4" main_tree_to_execute="X"><BehaviorTree ID="M"><Perceive/></BehaviorTree></root>',
            1,
            "'X' is not a BehaviorTree",
        ),
    ],
)
def test_errors_name_file_line_and_node(xml: str, line: int, needle: str) -> None:
    with pytest.raises(TreeError) as exc:
        load_tree_string(xml)
    msg = str(exc.value)
    assert msg.startswith(f"<string>:{line}: "), msg
    assert needle in msg and "\n" not in msg


def test_missing_tree_file_is_a_file_not_found_error() -> None:
    with pytest.raises(FileNotFoundError, match="no_such_tree"):
        load_tree("no_such_tree")


def test_subtree_ports_are_remapped_and_groot_model_is_ignored() -> None:
    xml = """<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence>
      <SelectTarget target="{chosen}"/>
      <SubTree ID="Go" goal="{chosen}"/>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Go">
    <NavigateTo target="{goal}"/>
  </BehaviorTree>
  <TreeNodesModel><Action ID="Perceive"/></TreeNodesModel>
</root>"""
    t = load_tree_string(xml)
    names = [n.name for n in t.root.iterate()]
    assert "Sequence.Go.NavigateTo" in names
    # the subtree's {goal} without remapping would be read from nowhere
    with pytest.raises(TreeError, match="reads blackboard key '/Go/goal'"):
        load_tree_string(xml.replace(' goal="{chosen}"', ""))


class CountFaces(MissionBehaviour):
    """A user's own behaviour: succeeds once ``n`` faces are done."""

    INPUT_PORTS = {"n": port(int, 1)}
    OUTPUT_PORTS: dict = {}
    BELIEFS = {"faces": READ}

    def update(self) -> Status:
        return Status.SUCCESS if len(self.world.faces.done) >= self.inp("n") else Status.FAILURE


def test_user_nodes_join_through_the_registry() -> None:
    from behaviors.testing import make_world

    xml = tree_with('      <CountFaces n="2"/>')
    with pytest.raises(TreeError, match="unknown node 'CountFaces'"):
        load_tree_string(xml)
    t = load_tree_string(xml, registry={**NODES, "CountFaces": CountFaces})
    wm = make_world()
    wm.faces.done |= {(1, 0), (1, 1)}
    setup_tree(t.root, wm.services)
    t.root.tick_once()
    assert t.root.status == Status.SUCCESS


VALID = (TREES_DIR / "inspect_one_column.xml").read_text()


@settings(max_examples=40, deadline=None)
@given(
    cut=st.integers(min_value=0, max_value=len(VALID) - 1),
    junk=st.sampled_from(["", "<", "&", "<X/>", '"']),
)
def test_fuzzed_trees_fail_only_with_tree_errors(cut: int, junk: str) -> None:
    text = VALID[:cut] + junk + VALID[cut + 1 :]
    try:
        load_tree_string(
            text.replace(
                '<include path="recoveries.xml"/>',
                (TREES_DIR / "recoveries.xml")
                .read_text()
                .split('<root BTCPP_format="4">')[1]
                .split("</root>")[0],
            )
        )
    except TreeError as exc:
        assert str(exc).startswith("<string>:") and "\n" not in str(exc)
    except FileNotFoundError:
        pass


def test_py_trees_builds_the_same_structure_as_the_file() -> None:
    t = load_tree_string(
        tree_with("      <Perceive/>\n      <Inverter><AllColumnsDone/></Inverter>")
    )
    assert isinstance(t.root, py_trees.composites.Sequence) and len(t.root.children) == 2
    assert isinstance(t.root.children[1], py_trees.decorators.Inverter)
