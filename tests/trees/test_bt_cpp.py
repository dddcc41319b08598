"""BT.CPP v4 nodes and attributes the loader accepts, checked against BehaviorTree.CPP's
documented semantics (behaviortree.dev): Parallel's success/failure counts, Delay, the
pre/post-condition attributes (SKIPPED mapped onto py_trees), ``_autoremap``, the generic
``<Action ID=...>`` form, Script / ScriptCondition, and number ports that refuse nan, inf and
out-of-range values."""

from __future__ import annotations

from typing import Any, ClassVar

import py_trees
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from py_trees.common import Status
from py_trees.ports import PortInformation, PortsMixin

from behaviors import NODES
from behaviors.base import MissionBehaviour, port
from behaviors.testing import make_world
from trees.loader import LoadedTree, TreeError, load_tree_string

S, F, R = Status.SUCCESS, Status.FAILURE, Status.RUNNING
LETTERS = {"S": S, "F": F, "R": R}


class Scripted(PortsMixin, py_trees.behaviour.Behaviour):
    """A leaf that returns the statuses spelled by ``statuses`` (S/F/R), one per tick, the last
    one for ever; counts its ticks and records how it was terminated."""

    INPUT_PORTS: ClassVar[dict] = {}
    OUTPUT_PORTS: ClassVar[dict] = {}
    PARAMS: ClassVar[dict[str, PortInformation]] = {"statuses": port(str, "S", "S/F/R per tick")}

    def __init__(self, name: str, statuses: str = "S", **kwargs: Any) -> None:
        super().__init__(name=name, **kwargs)
        self.statuses = statuses
        self.ticks = 0
        self.terminated: list[Status] = []

    def update(self) -> Status:
        letter = self.statuses[min(self.ticks, len(self.statuses) - 1)]
        self.ticks += 1
        return LETTERS[letter]

    def terminate(self, new_status: Status) -> None:
        self.terminated.append(new_status)


class Speed(MissionBehaviour):
    """A leaf with a ranged float port, to check values arriving through the blackboard."""

    INPUT_PORTS: ClassVar[dict] = {"speed_mps": port(float, 0.1, "forward speed", ge=0.0)}
    OUTPUT_PORTS: ClassVar[dict] = {}

    def update(self) -> Status:
        return S if self.inp("speed_mps") >= 0 else F


REGISTRY = {**NODES, "Scripted": Scripted, "Speed": Speed}


def tree(body: str, extra: str = "") -> str:
    return f"""<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
{body}
  </BehaviorTree>{extra}
</root>"""


@pytest.fixture(autouse=True)
def clean_blackboard() -> None:
    py_trees.blackboard.Blackboard.clear()


def load(body: str, extra: str = "") -> LoadedTree:
    return load_tree_string(tree(body, extra), registry=REGISTRY)


def node(t: LoadedTree, short_name: str) -> Any:
    return next(n for n in t.root.iterate() if n.name.split(".")[-1] == short_name)


def bb(key: str) -> Any:
    return py_trees.blackboard.Blackboard.storage.get(key)


# --- Parallel -------------------------------------------------------------------------------------
def test_parallel_success_count_2_of_3_succeeds_when_two_succeed_and_halts_the_third() -> None:
    t = load("""    <Parallel success_count="2" failure_count="1">
      <Scripted name="a" statuses="S"/>
      <Scripted name="b" statuses="RRS"/>
      <Scripted name="c" statuses="R"/>
    </Parallel>""")
    a, b, c = node(t, "a"), node(t, "b"), node(t, "c")
    t.root.tick_once()
    t.root.tick_once()
    assert t.root.status == R and (a.ticks, b.ticks, c.ticks) == (1, 2, 2)  # a is not re-ticked
    t.root.tick_once()
    assert t.root.status == S and b.ticks == 3
    assert c.terminated[-1] == Status.INVALID  # the running child is halted


def test_parallel_fails_at_failure_count_or_when_success_is_out_of_reach() -> None:
    t = load("""    <Parallel success_count="1" failure_count="2">
      <Scripted name="a" statuses="F"/>
      <Scripted name="b" statuses="RF"/>
      <Scripted name="c" statuses="R"/>
    </Parallel>""")
    t.root.tick_once()
    assert t.root.status == R  # one failure of the two allowed
    t.root.tick_once()
    assert t.root.status == F and node(t, "c").terminated[-1] == Status.INVALID
    # default success_count=-1 (all): one failure makes success impossible
    t = load("""    <Parallel failure_count="3">
      <Scripted name="a" statuses="F"/>
      <Scripted name="b" statuses="R"/>
      <Scripted name="c" statuses="R"/>
    </Parallel>""")
    t.root.tick_once()
    assert t.root.status == F


def test_parallel_all_must_succeed_by_default_and_counts_are_checked() -> None:
    t = load("""    <Parallel>
      <Scripted name="a" statuses="S"/>
      <Scripted name="b" statuses="RS"/>
    </Parallel>""")
    t.root.tick_once()
    assert t.root.status == R
    t.root.tick_once()
    assert t.root.status == S
    with pytest.raises(TreeError, match="success_count=3 can never be reached with 2 children"):
        load("""    <Parallel success_count="3"><Scripted/><Scripted name="b"/></Parallel>""")
    with pytest.raises(TreeError, match="unknown port 'policy'"):
        load("""    <Parallel policy="success_on_all"><Scripted/></Parallel>""")


# --- Delay ----------------------------------------------------------------------------------------
def test_delay_waits_delay_msec_of_mission_time_then_ticks_the_child() -> None:
    wm = make_world()
    t = load("""    <Delay delay_msec="500"><Scripted name="a" statuses="S"/></Delay>""")
    a = node(t, "a")
    for _ in range(5):  # 0.0 .. 0.4 s
        t.root.tick_once()
        assert t.root.status == R and a.ticks == 0
        wm.services.robot.step(0.1)
    t.root.tick_once()  # 0.5 s
    assert t.root.status == S and a.ticks == 1
    t.root.tick_once()  # a new activation waits again
    assert t.root.status == R and a.ticks == 1
    with pytest.raises(TreeError, match="port delay_msec: expected a number >= 0, got '-5'"):
        load("""    <Delay delay_msec="-5"><Scripted/></Delay>""")
    with pytest.raises(TreeError, match="missing required attribute 'delay_msec'"):
        load("""    <Delay><Scripted/></Delay>""")


# --- pre-conditions and SKIPPED -------------------------------------------------------------------
def test_skip_if_skips_the_node_and_sequence_and_fallback_go_on() -> None:
    t = load("""    <Sequence>
      <Script code="door := 'open'"/>
      <Scripted name="knock" statuses="F" _skipIf="door == 'open'"/>
      <Scripted name="enter" statuses="S"/>
    </Sequence>""")
    t.root.tick_once()
    knock, enter = node(t, "knock"), node(t, "enter")
    assert t.root.status == S and knock.ticks == 0 and knock.skipped and enter.ticks == 1
    # under a Fallback the skipped child is passed over too: the next child decides
    t = load("""    <Fallback>
      <ForceFailure><Script name="init" code="x := 1"/></ForceFailure>
      <Scripted name="a" statuses="S" _skipIf="x == 1"/>
      <Scripted name="b" statuses="F"/>
    </Fallback>""")
    t.root.tick_once()
    assert t.root.status == F and node(t, "a").ticks == 0 and node(t, "b").ticks == 1


def test_all_children_skipped_skips_the_parent_and_decorators_pass_a_skip_on() -> None:
    # BT.CPP: a Sequence whose children are all SKIPPED is SKIPPED; Inverter of SKIPPED is SKIPPED
    t = load("""    <Fallback name="root">
      <Sequence name="all_skipped">
        <Scripted name="a" _skipIf="true"/>
        <Inverter name="inv"><Scripted name="b" _skipIf="true"/></Inverter>
      </Sequence>
      <Scripted name="c" statuses="S"/>
    </Fallback>""")
    t.root.tick_once()
    seq, inv, c = node(t, "all_skipped"), node(t, "inv"), node(t, "c")
    assert inv.skipped and seq.skipped  # not inverted: the Sequence would otherwise have failed
    assert c.ticks == 1 and t.root.status == S  # the skipped Sequence did not end the Fallback


def test_success_if_and_failure_if_return_without_ticking_and_run_post_conditions() -> None:
    t = load("""    <Sequence>
      <Script code="n := 0; ok := false"/>
      <Scripted name="a" statuses="F" _successIf="n == 0" _onSuccess="ok := true" _post="n += 1"/>
      <Scripted name="b" statuses="S" _failureIf="n == 1" _onFailure="why := 'n was 1'"/>
    </Sequence>""")
    t.root.tick_once()
    assert t.root.status == F and node(t, "a").ticks == 0 and node(t, "b").ticks == 0
    assert (bb("/ok"), bb("/n"), bb("/why")) == (True, 1, "n was 1")


def test_while_halts_a_running_node_when_it_turns_false() -> None:
    t = load("""    <Sequence>
      <Script code="go := true; halted := false"/>
      <Scripted name="drive" statuses="R" _while="go" _onHalted="halted := true"/>
      <Scripted name="after" statuses="S"/>
    </Sequence>""")
    drive = node(t, "drive")
    t.root.tick_once()
    t.root.tick_once()
    assert t.root.status == R and drive.ticks == 2
    py_trees.blackboard.Blackboard.set("/go", False)
    t.root.tick_once()
    assert drive.ticks == 2 and drive.terminated[-1] == Status.INVALID  # halted, not ticked
    assert bb("/halted") is True and node(t, "after").ticks == 1 and t.root.status == S
    # _while false before the node starts: skipped like _skipIf
    t = load("""    <Sequence><Scripted name="x" _while="false"/></Sequence>""")
    t.root.tick_once()
    assert node(t, "x").ticks == 0 and node(t, "x").skipped


# --- Script ---------------------------------------------------------------------------------------
def test_script_declares_and_computes_on_the_blackboard() -> None:
    t = load("""    <Sequence>
      <Script code="A:=1; B:=A+2"/>
      <ScriptCondition name="check" code="B == 3 &amp;&amp; A &lt; B"/>
    </Sequence>""")
    t.root.tick_once()
    assert (bb("/A"), bb("/B")) == (1, 3) and t.root.status == S
    t = load("""    <Sequence><Script code="A:=1"/><ScriptCondition code="A &gt; 1"/></Sequence>""")
    t.root.tick_once()
    assert t.root.status == F


def test_script_variables_live_in_the_subtree_and_feed_ports() -> None:
    t = load(
        """    <Sequence>
      <Script code="v := 0.25"/>
      <SubTree ID="Sub" speed="{v}"/>
    </Sequence>""",
        """
  <BehaviorTree ID="Sub">
    <Sequence>
      <Script code="local := speed * 2"/>
      <Speed speed_mps="{local}"/>
    </Sequence>
  </BehaviorTree>""",
    )
    t.root.tick_once()
    assert t.root.status == S and bb("/Sub/local") == 0.5 and bb("/local") is None


def test_root_variables_and_conditions_on_a_subtree() -> None:
    t = load(
        """    <Sequence>
      <Script code="skip_sub := false"/>
      <SubTree ID="Sub" name="first" _skipIf="skip_sub" _onSuccess="skip_sub := true"/>
      <SubTree ID="Sub" name="second" _skipIf="skip_sub"/>
    </Sequence>""",
        """
  <BehaviorTree ID="Sub">
    <Script name="count" code="@runs := 1"/>
  </BehaviorTree>""",
    )
    t.root.tick_once()
    first, second = (n for n in t.root.iterate() if n.name.endswith(".count"))
    assert t.root.status == S and bb("/runs") == 1  # @runs is the root blackboard's
    assert not first.skipped and second.skipped  # the second instance saw skip_sub (parent's)


def test_script_errors_name_file_line_node_and_column() -> None:
    with pytest.raises(TreeError) as exc:
        load("""    <Sequence>\n      <Script code="A:="/>\n    </Sequence>""")
    assert (
        str(exc.value) == "<string>:4: <Script>: code: expected a value, found the end at column 4"
    )
    with pytest.raises(
        TreeError, match=r"_skipIf: expected ';' or the end, found '\(' at column 11"
    ):
        load("""    <Scripted _skipIf="__import__('os')"/>""")
    with pytest.raises(TreeError, match="variable 'ghost' .* is read but no node writes it"):
        load("""    <ScriptCondition code="ghost &gt; 1"/>""")
    with pytest.raises(TreeError, match="unknown attribute '_skipif'"):
        load("""    <Scripted _skipif="true"/>""")


def test_a_runtime_value_outside_a_port_range_is_refused() -> None:
    t = load("""    <Sequence><Script code="v := -1.0"/><Speed speed_mps="{v}"/></Sequence>""")
    with pytest.raises(ValueError, match=r"port speed_mps: expected a number >= 0, got -1.0"):
        t.root.tick_once()


# --- _autoremap and generic forms -----------------------------------------------------------------
SUB_READS_X = """
  <BehaviorTree ID="Sub">
    <Sequence>
      <ScriptCondition code="x == 7"/>
      <Script code="y := x + 1"/>
    </Sequence>
  </BehaviorTree>"""


def test_autoremap_shares_every_key_of_the_subtree_with_the_parent() -> None:
    body = """    <Sequence>
      <Script code="x := 7"/>
      <SubTree ID="Sub"{attr}/>
      <ScriptCondition name="sees_y" code="y == 8"/>
    </Sequence>"""
    t = load(body.format(attr=' _autoremap="true"'), SUB_READS_X)
    t.root.tick_once()
    assert t.root.status == S and bb("/y") == 8
    with pytest.raises(TreeError, match=r"variable 'x' \(blackboard key '/Sub/x'\)"):
        load(body.format(attr=""), SUB_READS_X)


def test_generic_action_and_condition_forms() -> None:
    t = load("""    <Sequence>
      <Action ID="Scripted" name="a" statuses="S"/>
      <Condition ID="AlwaysSuccess"/>
      <Control ID="Fallback"><Action ID="AlwaysFailure"/><Action ID="AlwaysSuccess"/></Control>
    </Sequence>""")
    t.root.tick_once()
    assert t.root.status == S and type(node(t, "a")) is Scripted
    with pytest.raises(
        TreeError, match=r"<string>:3: <Action name='x'>: <Action> needs ID=\"<node>\""
    ):
        load("""    <Action name="x"/>""")


# --- number ports ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("attrs", "message"),
    [
        ('speed_mps="nan"', "port speed_mps: expected a finite number, got 'nan'"),
        ('speed_mps="inf"', "port speed_mps: expected a finite number, got 'inf'"),
        ('speed_mps="-0.1"', "port speed_mps: expected a number >= 0, got '-0.1'"),
        ('max_searches="0"', "port max_searches: expected a number >= 1, got '0'"),
        (
            'search_sweep_deg="270"',
            "port search_sweep_deg: expected a number >= 0, <= 180, got '270'",
        ),
    ],
)
def test_float_ports_refuse_nan_inf_and_out_of_range(attrs: str, message: str) -> None:
    with pytest.raises(TreeError) as exc:
        load(f"""    <AdvanceUntilColumnFound name="Find" {attrs}/>""")
    assert str(exc.value) == f"<string>:3: <AdvanceUntilColumnFound name='Find'> {message}"
    load("""    <AdvanceUntilColumnFound name="Find" speed_mps="0.0" search_sweep_deg="180"/>""")


FEATURES = tree(
    """    <Sequence>
      <Script code="n := 0; go := true"/>
      <Parallel success_count="1" failure_count="-1">
        <Delay delay_msec="100"><Scripted statuses="S" _while="go" _post="n += 1"/></Delay>
        <Action ID="Scripted" name="b" statuses="RS" _skipIf="n &gt; 3"/>
      </Parallel>
      <SubTree ID="Sub" _autoremap="true"/>
    </Sequence>""",
    """
  <BehaviorTree ID="Sub">
    <ScriptCondition code="n &gt;= 0 &amp;&amp; go"/>
  </BehaviorTree>""",
)


@settings(max_examples=60, deadline=None)
@given(
    cut=st.integers(min_value=0, max_value=len(FEATURES) - 1),
    junk=st.sampled_from(["", "<", "&", '"', "{", "_", ";", ":=", "'", "&amp;&amp;", "("]),
)
def test_fuzzed_feature_trees_fail_only_with_tree_errors(cut: int, junk: str) -> None:
    try:
        load_tree_string(FEATURES[:cut] + junk + FEATURES[cut + 1 :], registry=REGISTRY)
    except TreeError as exc:
        assert str(exc).startswith("<string>:") and "\n" not in str(exc)
