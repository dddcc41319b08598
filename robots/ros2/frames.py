"""Colour + depth (+ labels) messages paired by stamp into ``RgbdFrame``s (thread-safe, no DDS).

The RealSense driver publishes colour and aligned depth as separate topics with the same stamp;
they arrive in either order and either may be lost. ``FrameAssembler`` keeps the last few of each,
makes a frame from the newest set whose stamps agree within a tolerance, and drops everything
older, so ``take()`` always hands out the newest complete frame, once.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from typing import Any

from core.camera import CameraIntrinsics, RgbdFrame
from robots.ros2.convert import image_to_depth_m, image_to_labels, image_to_rgb, stamp_to_s


class FrameAssembler:
    """Pairs image messages by ``header.stamp``; callbacks add, the mission takes."""

    def __init__(
        self, tolerance_s: float = 0.015, with_labels: bool = False, keep: int = 6
    ) -> None:
        self.tolerance_s = tolerance_s
        self.with_labels = with_labels
        self._lock = threading.Lock()
        self._queues: dict[str, collections.deque[tuple[float, Any]]] = {
            k: collections.deque(maxlen=keep) for k in ("colour", "depth", "labels")
        }
        self.last_rx = {"colour": -math.inf, "depth": -math.inf, "labels": -math.inf}
        """Monotonic time of the last message of each kind."""
        self.intrinsics: CameraIntrinsics | None = None
        self._frame: RgbdFrame | None = None
        self._rx_wall: dict[float, float] = {}
        self.paired = 0
        self.returned = 0
        self.rejected = 0
        self.last_reject = ""

    def set_intrinsics(self, K: CameraIntrinsics) -> None:
        with self._lock:
            self.intrinsics = K

    def add(self, kind: str, msg: Any) -> RgbdFrame | None:
        """Add a ``colour``, ``depth`` or ``labels`` message; returns a frame if it completed one."""
        with self._lock:
            self.last_rx[kind] = time.monotonic()
            self._queues[kind].append((stamp_to_s(msg.header.stamp), msg))
            match = self._match()
            K = self.intrinsics
        if match is None or K is None:
            return None
        t, cm, dm, lm = match
        rgb, depth = image_to_rgb(cm), image_to_depth_m(dm)
        labels = image_to_labels(lm) if lm is not None else None
        if rgb.shape[:2] != depth.shape or rgb.shape[:2] != (K.height, K.width):
            with self._lock:
                self.rejected += 1
                self.last_reject = (
                    f"colour {rgb.shape[1]}x{rgb.shape[0]}, depth {depth.shape[1]}x{depth.shape[0]}"
                    f", camera_info {K.width}x{K.height}"
                )
            return None
        frame = RgbdFrame(t=t, rgb=rgb, depth_m=depth, intrinsics=K, gt_labels=labels)
        with self._lock:
            if self._frame is None or frame.t > self._frame.t:
                self._frame = frame
            self.paired += 1
            self._rx_wall[t] = time.time()
            while len(self._rx_wall) > 64:
                self._rx_wall.pop(next(iter(self._rx_wall)))
        return frame

    def _match(self) -> tuple[float, Any, Any, Any] | None:
        """Newest colour whose depth (and labels) agree in stamp; consumes it and all older."""
        tol = self.tolerance_s
        q = self._queues
        best = None
        for tc, cm in q["colour"]:
            if best is not None and tc <= best[0]:
                continue
            dm = next((m for td, m in q["depth"] if abs(td - tc) <= tol), None)
            if dm is None:
                continue
            lm = None
            if self.with_labels:
                lm = next((m for tl, m in q["labels"] if abs(tl - tc) <= tol), None)
                if lm is None:
                    continue
            best = (tc, cm, dm, lm)
        if best is not None:
            for dq in q.values():
                while dq and dq[0][0] <= best[0] + tol:
                    dq.popleft()
        return best

    def take(self) -> RgbdFrame | None:
        """The newest complete frame not yet taken, or None."""
        with self._lock:
            frame, self._frame = self._frame, None
            if frame is not None:
                self.returned += 1
        return frame

    def pending(self) -> bool:
        with self._lock:
            return self._frame is not None

    def receipt_wall(self, t: float) -> float | None:
        """``time.time()`` when the frame stamped ``t`` was completed (recent frames only)."""
        with self._lock:
            return self._rx_wall.get(t)

    def camera_age_s(self) -> float:
        """Seconds since the staler of colour and depth last arrived (inf before any)."""
        with self._lock:
            return time.monotonic() - min(self.last_rx["colour"], self.last_rx["depth"])
