"""Offline tracking of a recorded sequence: a second pass with the camera's velocity at each
frame from the first pass's trajectory.

Tracking online knows the velocity only up to the previous frame, so the timing compensation
(``motion``) of a hand-held camera whose turn rate changes from frame to frame lags behind; a
recording has the frames after it too, and the central difference of the first pass's poses is
the velocity at the frame's time.
"""

from __future__ import annotations

import numpy as np

from perception.slam.geometry import inv, so3_log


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
