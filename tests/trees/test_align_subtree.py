"""The AlignToFace subtree (trees/align.xml): the shipped trees expand it into the alignment
leaves, and a tree that still uses the former AlignToFace node is refused with the fix."""

from __future__ import annotations

import pytest

from behaviors.align import ALIGN_LEAVES
from trees.loader import TreeError, load_tree, load_tree_string


@pytest.mark.parametrize("name", ["inspect_columns", "inspect_columns_tour", "inspect_one_column"])
def test_shipped_trees_align_with_the_subtree_leaves_in_order(name: str) -> None:
    root = load_tree(name).root
    leaves = [type(n).__name__ for n in root.iterate() if type(n).__name__ in ALIGN_LEAVES]
    assert leaves == [
        "TurnToFace",
        "CorrectStandoff",
        "WaitForMapSettled",
        "TurnToFace",
        "CorrectLateral",
    ]


def test_lab_scale_composes_the_same_leaves_itself() -> None:
    root = load_tree("lab_scale").root
    leaves = [n.name.rsplit(".", 1)[-1] for n in root.iterate() if type(n).__name__ in ALIGN_LEAVES]
    assert leaves == [
        "TurnToFace",
        "CorrectStandoff",
        "WaitForMapSettled",
        "TurnAgain",
        "CorrectLateral",
    ]


OLD = """<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence>
      <SelectTarget target="{target}"/>
      <AlignToFace name="Align" target="{target}"/>
    </Sequence>
  </BehaviorTree>
</root>
"""


def test_the_former_align_node_is_refused_with_the_subtree_to_use() -> None:
    with pytest.raises(TreeError) as err:
        load_tree_string(OLD)
    text = str(err.value)
    assert "'AlignToFace' is a subtree, not a node" in text
    assert '<SubTree ID="AlignToFace" .../>' in text and '<include path="align.xml"/>' in text
