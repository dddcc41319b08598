"""Typed outcomes of navigation: the state of a goal (``NavState``) and why it failed
(``NavError``), as Nav2's action results carry an ``error_code_id`` a tree can branch on.

Both are ``StrEnum``: a member is its own readable value (``NavError.NO_PATH == "no_path"``),
so JSON outputs, timeline lines and log text stay as people read them, and code compares
members, never literals. ``parse_codes`` reads the ``"DEADLOCK;PROGRESS_TIMEOUT"`` lists tree
files write.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable


class NavState(enum.StrEnum):
    """Where a navigation goal (or a recovery motion) stands after a control step."""

    RUNNING = "running"
    """Still driving (or turning); send the command and step again."""
    SUCCEEDED = "succeeded"
    """At the goal within its tolerances (a recovery motion: done)."""
    FAILED = "failed"
    """Given up; the status's ``error`` says why. Sticky until the next goal."""


class NavError(enum.StrEnum):
    """Why navigation failed (``NONE`` while it has not). The value is the lower-case name."""

    NONE = "none"
    """No failure."""
    NO_GOAL = "no_goal"
    """There is no goal: none was set, or the target's column left the map."""
    CANCELLED = "cancelled"
    """The goal was cancelled before it was reached (the behaviour was halted)."""
    GOAL_OUTSIDE_MAP = "goal_outside_map"
    """The goal lies outside the occupancy grid the planner plans on."""
    GOAL_IN_COLLISION = "goal_in_collision"
    """The goal cell is an obstacle or within the robot's inscribed radius of one (after
    inflation), or the map found no free goal for the face: no recovery of the robot frees it."""
    NO_PATH = "no_path"
    """No path in the map from the robot to a free goal (the goal is walled in)."""
    BLOCKED_BY_UNMAPPED = "blocked_by_unmapped"
    """A path existed, then an obstacle the map did not have (seen live, or newly mapped)
    blocked it and no way round is left."""
    DETOUR = "detour"
    """The only path is far longer than the way there (``NavParams.max_detour_factor``): on a
    robot's own map that is usually stray points walling the goal in."""
    DEADLOCK = "deadlock"
    """The local planner oscillates (turns back and forth) without getting anywhere."""
    PROGRESS_TIMEOUT = "progress_timeout"
    """The robot did not move ``NavParams.required_movement_m`` within
    ``NavParams.time_allowance_s`` (stuck), or the final turn at the goal did not converge."""
    TIMEOUT = "timeout"
    """The behaviour's own time limit (``timeout_s``) ran out while the robot was moving."""
    OVER_BUDGET = "over_budget"
    """The behaviour's time budget for the distance (``budget_s_per_m``) ran out."""
    TRACKING_LOST = "tracking_lost"
    """Visual tracking was lost on the way (or at the face) too often to go on."""
    NOT_ALIGNED = "not_aligned"
    """At the goal, but the robot could not line up with the face (too far from the viewpoint,
    or out of time turning)."""
    GOAL_SHIFTED = "goal_shifted"
    """The face seen from the goal is centred elsewhere along it: its goal was moved there, so
    navigate to it again (``behaviors.align.CorrectLateral``). Not a failure of the face."""

    @property
    def meaning(self) -> str:
        """One line saying what the code means (its docstring above)."""
        return _MEANINGS[self]


_MEANINGS: dict[NavError, str] = {
    NavError.NONE: "no failure",
    NavError.NO_GOAL: "no goal: none set, or the target's column left the map",
    NavError.CANCELLED: "the goal was cancelled before it was reached",
    NavError.GOAL_OUTSIDE_MAP: "the goal lies outside the occupancy grid",
    NavError.GOAL_IN_COLLISION: "the goal cell is an obstacle or inside its inflation",
    NavError.NO_PATH: "no path in the map to the goal",
    NavError.BLOCKED_BY_UNMAPPED: "an obstacle the map did not have blocked the path",
    NavError.DETOUR: "the only path is far longer than the way there",
    NavError.DEADLOCK: "the local planner oscillates without getting anywhere",
    NavError.PROGRESS_TIMEOUT: "the robot made no progress within the time allowance",
    NavError.TIMEOUT: "the behaviour's time limit ran out",
    NavError.OVER_BUDGET: "the time budget for the distance ran out",
    NavError.TRACKING_LOST: "visual tracking was lost there too often",
    NavError.NOT_ALIGNED: "could not line up with the face at the goal",
    NavError.GOAL_SHIFTED: "the face is centred elsewhere along it: the goal moved there",
}

MOTION_ERRORS: frozenset[NavError] = frozenset(
    {NavError.DEADLOCK, NavError.PROGRESS_TIMEOUT, NavError.BLOCKED_BY_UNMAPPED}
)
"""The robot is stuck where it stands: moving it (backing up) and planning again may help
(Nav2's ``WouldAControllerRecoveryHelp``)."""

MAP_ERRORS: frozenset[NavError] = frozenset(
    {NavError.NO_PATH, NavError.DETOUR, NavError.BLOCKED_BY_UNMAPPED}
)
"""The map walls the goal in: clearing stray points and looking again may help (Nav2's
``WouldAPlannerRecoveryHelp``)."""

GOAL_ERRORS: frozenset[NavError] = frozenset(
    {NavError.GOAL_IN_COLLISION, NavError.GOAL_OUTSIDE_MAP, NavError.NO_GOAL}
)
"""The goal itself cannot be stood on: no recovery motion helps; pick another viewpoint or the
next face."""

REGION_RETRY_ERRORS: frozenset[NavError] = frozenset(
    {NavError.GOAL_IN_COLLISION, NavError.GOAL_OUTSIDE_MAP, NavError.NO_PATH, NavError.DETOUR}
)
"""Failures for which another pose of the same viewpoint region is worth trying at once."""


def parse_codes(text: str | Iterable[str]) -> frozenset[NavError]:
    """The codes of ``"DEADLOCK;PROGRESS_TIMEOUT"`` (names or values, any case, separated by
    ``;``, ``,`` or spaces). ValueError naming the unknown word and the known codes."""
    words = text.replace(",", ";").replace(" ", ";").split(";") if isinstance(text, str) else text
    out = set()
    for word in words:
        w = word.strip()
        if not w:
            continue
        try:
            out.add(NavError[w.upper()])
        except KeyError:
            known = ", ".join(e.name for e in NavError)
            raise ValueError(f"unknown navigation error code '{w}' (known: {known})") from None
    return frozenset(out)


def as_error(value: object) -> NavError:
    """``value`` (a NavError, or its name or value as text; empty: ``NONE``) as a NavError;
    ValueError for any other text."""
    if isinstance(value, NavError):
        return value
    text = str(value or "").strip()
    if not text:
        return NavError.NONE
    try:
        return NavError[text.upper()]
    except KeyError:
        raise ValueError(f"not a navigation error code: '{text}'") from None
