"""Where a mission's robot time goes: driving, turning in place, aligning, capturing, waiting,
recovering, exploring; in total and per face.

Each tick is put in one activity from the leaf that is running (the tree's tip) and the robot's
measured motion over that tick. The split is what the speed work cuts: a mission far above its
kinematic bound shows here whether it drives slowly, turns a lot, waits for the map or recovers.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

ACTIVITIES = (
    "driving",
    "turning",
    "waiting",
    "aligning",
    "tilting",
    "capturing",
    "recovering",
    "exploring",
    "other",
)
"""Activities in report order. ``driving``/``turning``/``waiting`` are the navigation leaf's
ticks split by motion (``waiting``: standing still while it plans or waits for the map);
``waiting`` also holds the alignment's wait for the map to settle (``WaitForMapSettled``)."""

NAVIGATION_LEAVES = frozenset({"NavigateTo", "FollowPath", "NavigateToPose"})
ALIGN_LEAVES = frozenset({"AlignToFace", "TurnToFace", "CorrectStandoff", "CorrectLateral"})
MAP_WAIT_LEAVES = frozenset({"WaitForMapSettled"})
"""Standing at the face for the map to digest the view: counted as ``waiting``."""
TILT_LEAVES = frozenset({"TiltCamera"})
CAPTURE_LEAVES = frozenset({"CaptureImages", "CaptureViewImage"})
RECOVERY_LEAVES = frozenset(
    {"Spin", "BackUp", "BackOut", "Wait", "ClearCostmap", "RecoverTracking", "Delay"}
)
EXPLORE_LEAVES = frozenset({"AdvanceUntilColumnFound", "ExploreForColumns"})


@dataclass(frozen=True)
class MotionThresholds:
    """What counts as moving (measured odometry speeds)."""

    v_mps: float = 0.02
    """Forward speed above which a tick counts as driving."""
    w_radps: float = 0.05
    """Yaw rate above which a tick without forward motion counts as turning in place."""


def classify(
    leaf: str | None, v_mps: float, w_radps: float, thresholds: MotionThresholds | None = None
) -> str:
    """The activity of one tick: ``leaf`` is the running leaf's node type (class name)."""
    th = thresholds or MotionThresholds()
    if leaf in ALIGN_LEAVES:
        return "aligning"
    if leaf in MAP_WAIT_LEAVES:
        return "waiting"
    if leaf in TILT_LEAVES:
        return "tilting"
    if leaf in CAPTURE_LEAVES:
        return "capturing"
    if leaf in RECOVERY_LEAVES:
        return "recovering"
    if leaf in EXPLORE_LEAVES:
        return "exploring"
    if leaf in NAVIGATION_LEAVES:
        if abs(v_mps) > th.v_mps:
            return "driving"
        if abs(w_radps) > th.w_radps:
            return "turning"
        return "waiting"
    return "other"


class TimeBudget:
    """Accumulates robot time per activity, in total and per face (``(column, face)``)."""

    def __init__(self, thresholds: MotionThresholds | None = None) -> None:
        self.thresholds = thresholds or MotionThresholds()
        self.total: dict[str, float] = defaultdict(float)
        self.by_face: dict[tuple[int, int], dict[str, float]] = defaultdict(
            lambda: defaultdict(float)
        )

    def add(
        self,
        dt_s: float,
        leaf: str | None,
        v_mps: float,
        w_radps: float,
        face: tuple[int, int] | None = None,
    ) -> str:
        activity = classify(leaf, v_mps, w_radps, self.thresholds)
        self.total[activity] += dt_s
        if face is not None:
            self.by_face[face][activity] += dt_s
        return activity

    def as_dict(self) -> dict[str, object]:
        """``summary.json``'s ``time_budget``: seconds per activity (all activities listed)."""

        def rounded(d: dict[str, float]) -> dict[str, float]:
            return {a: round(d.get(a, 0.0), 2) for a in ACTIVITIES}

        return {
            "total_s": round(sum(self.total.values()), 2),
            "by_activity_s": rounded(self.total),
            "by_face_s": {f"{c}:{f}": rounded(d) for (c, f), d in sorted(self.by_face.items())},
        }
