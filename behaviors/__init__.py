"""py_trees behaviours of the inspection mission, the composites/decorators py_trees lacks, and
``NODES``: the explicit registry of every tag a tree file may use (see ``trees.loader``)."""

from __future__ import annotations

from behaviors.align import CorrectLateral, CorrectStandoff, TurnToFace, WaitForMapSettled
from behaviors.beliefs import Beliefs
from behaviors.capture import CaptureImages, CaptureViewImage
from behaviors.control import CONTROL_NODES
from behaviors.explore import DismissStrayColumns, ExploreForColumns
from behaviors.motion import (
    AdvanceUntilColumnFound,
    BackOut,
    BackUp,
    ClearCostmap,
    NavErrorIs,
    NavigateTo,
    Spin,
    Wait,
)
from behaviors.perception import IsTrackingOk, Perceive, RecoverTracking
from behaviors.services import MissionServices
from behaviors.targets import AllColumnsDone, FaceDone, SelectTarget, SkipFace
from behaviors.viewing import (
    FinishFaceViews,
    MeasureFace,
    NavigateToPose,
    NextView,
    PlanFaceViews,
    SkipView,
    TiltCamera,
)
from behaviors.world_model import MissionParams, Target, World

MISSION_NODES: dict[str, type] = {
    cls.__name__: cls
    for cls in (
        Perceive,
        IsTrackingOk,
        RecoverTracking,
        AdvanceUntilColumnFound,
        ExploreForColumns,
        DismissStrayColumns,
        SelectTarget,
        NavigateTo,
        NavErrorIs,
        TurnToFace,
        CorrectStandoff,
        WaitForMapSettled,
        CorrectLateral,
        CaptureImages,
        FaceDone,
        AllColumnsDone,
        SkipFace,
        Spin,
        BackUp,
        BackOut,
        Wait,
        ClearCostmap,
        PlanFaceViews,
        NextView,
        TiltCamera,
        NavigateToPose,
        CaptureViewImage,
        MeasureFace,
        SkipView,
        FinishFaceViews,
    )
}
"""Leaf behaviours by tag."""

NODES: dict[str, type] = {**CONTROL_NODES, **MISSION_NODES}
"""Every registered tag (BT.CPP's Sequence / Fallback / Parallel / Inverter are in CONTROL_NODES)."""

__all__ = [
    "NODES",
    "MISSION_NODES",
    "CONTROL_NODES",
    "Beliefs",
    "MissionParams",
    "MissionServices",
    "Target",
    "World",
]
