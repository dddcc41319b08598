"""navigation.api: the navigator's phases are ``NavPhase`` members whose text is unchanged, and
the navigator and the test kit's fake fit the ``GoalNavigator`` Protocol's outcome."""

import json
import math

import numpy as np

from behaviors.testing import FakeNavigator
from navigation.api import NavPhase
from navigation.errors import NavState
from navigation.limits import KinematicLimits
from navigation.navigator import Navigator
from navigation.testing import UnicycleSim

LIM = KinematicLimits()  # TurtleBot3 Burger


def test_the_navigator_reports_each_phase_as_a_member() -> None:
    nav = Navigator(LIM)
    grid = UnicycleSim(LIM, np.zeros(3), []).grid(bounds=(-2, -2, 2, 2))
    at_origin, still = (0.0, 0.0, 0.0), (0.0, 0.0)
    nav.set_goal((1.0, 0.0, 0.0))  # straight ahead: drive
    st = nav.update(0.0, at_origin, still, grid)
    assert st.state is NavState.RUNNING and st.phase is NavPhase.APPROACH
    nav.set_goal((-1.0, 0.0, 0.0))  # behind: the path leaves at 180 deg, turn to it first
    st = nav.update(0.1, at_origin, still, grid)
    assert st.phase is NavPhase.SHIM and st.w != 0.0 and st.v == 0.0
    nav.set_goal((0.0, 0.0, math.pi / 2))  # here, facing 90 deg off: the final turn
    st = nav.update(0.2, at_origin, still, grid)
    assert st.phase is NavPhase.ROTATE and st.w > 0.0
    st = nav.update(0.3, (0.0, 0.0, math.pi / 2), still, grid)
    assert st.state is NavState.SUCCEEDED and st.phase is NavPhase.NONE


def test_phases_read_as_the_words_they_replaced() -> None:
    # what timeline lines (``status.reason``) and JSON carry is byte-identical
    assert [str(p) for p in NavPhase] == ["", "approach", "blocked", "shim", "rotate"]
    assert json.dumps({"phase": NavPhase.SHIM}) == '{"phase": "shim"}'
    assert f"goal not reached ({NavPhase.BLOCKED})" == "goal not reached (blocked)"


def test_the_fake_navigator_speaks_the_same_phases() -> None:
    fake = FakeNavigator(max_v=0.2)
    fake.set_goal((1.0, 0.0, math.pi / 2), 0.1, 0.05)
    assert fake.update(0.0, (0.0, 0.0, 0.0), (0.0, 0.0), None).phase is NavPhase.APPROACH
    st = fake.update(0.1, (1.0, 0.0, 0.0), (0.0, 0.0), None)
    assert st.phase is NavPhase.ROTATE and st.reason == "rotate"
