"""Offline tracking of a recorded sequence: a second pass with the camera's velocity at each
frame from the first pass's trajectory.

Tracking online knows the velocity only up to the previous frame, so the timing compensation
(``motion``) of a hand-held camera whose turn rate changes from frame to frame lags behind; a
recording has the frames after it too, and the central difference of the first pass's poses is
the velocity at the frame's time. A last step (``refine_trajectory``) solves each frame
that is not a keyframe again against the final, bundle-adjusted map.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from core.camera import RgbdFrame
from perception.slam.geometry import inv, so3_log

if TYPE_CHECKING:
    from perception.slam.tracker import Slam


def central_twists(
    stamps: np.ndarray, poses: np.ndarray, at: np.ndarray
) -> list[np.ndarray | None]:
    """(v, w) per second in the camera frame at each time of ``at`` (N,): from the tracked
    poses (M, 4, 4) on either side of it (a one-sided difference at the ends); None where the
    trajectory has no pose within 0.1 s on either side."""
    stamps = np.asarray(stamps, dtype=np.float64)
    out: list[np.ndarray | None] = []
    for t in np.asarray(at, dtype=np.float64):
        k = int(np.searchsorted(stamps, t))
        here = k < len(stamps) and abs(stamps[k] - t) < 1e-9
        lo = k - 1 if k > 0 else None
        hi = (k + 1 if here else k) if (k + 1 if here else k) < len(stamps) else None
        if here and lo is None:
            lo = k
        if here and hi is None:
            hi = k
        if lo is None or hi is None or hi == lo or stamps[hi] - stamps[lo] > 0.2:
            out.append(None)
            continue
        D = inv(poses[lo]) @ poses[hi]
        dt = stamps[hi] - stamps[lo]
        out.append(np.r_[D[:3, 3], so3_log(D[:3, :3])] / dt)
    return out


def refine_trajectory(
    slam: Slam,
    frames: Iterable[RgbdFrame],
    stamps: np.ndarray,
    poses: np.ndarray,
    twists: Sequence[np.ndarray | None] | None = None,
) -> tuple[np.ndarray, int]:
    """Every tracked frame that is not a keyframe solved again against the final map.

    While tracking, a frame is placed against the map as it stood then: points one or two
    keyframes old, before local BA refined them and before the keyframes after the frame added
    theirs. Only keyframes get the refined map's poses (BA moves them and the frames tracked
    against them with them); a frame's own error stays, and on a fast hand-held turn (motion
    blur, a rolling shutter) it is where the trajectory is worst. Offline the final map is
    known: each such frame is matched and solved again against it, from its tracked pose
    (``Slam.relocate``), with its velocity for the timing compensation (``twists``, one per
    frame of ``frames``, in their order, as given to ``track``). Keyframes keep their BA poses;
    a frame the solve does not hold keeps its tracked pose. ``frames`` is read once, in order
    (a generator reading them from disk one by one will do). Deterministic, like inline
    tracking.

    Returns the poses (N, 4, 4) in the order of ``stamps`` and how many were solved again.
    """
    out = np.array(poses, dtype=np.float64, copy=True)
    at = {round(float(t), 6): i for i, t in enumerate(stamps)}
    keyframes = {round(float(kf.t), 6) for kf in slam.keyframes.frames}
    n = 0
    for k, f in enumerate(frames):
        key = round(float(f.t), 6)
        i = at.get(key)
        if i is None or key in keyframes:
            continue
        T = slam.relocate(f, out[i], None if twists is None else twists[k])
        if T is not None:
            out[i] = T
            n += 1
    return out, n
