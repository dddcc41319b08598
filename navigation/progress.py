"""Progress (deadlock) checker with Nav2's semantics, and an oscillation detector."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np


class ProgressChecker:
    """Nav2 ``SimpleProgressChecker``: the robot must move ``required_movement_m`` away from the
    last progress pose within ``time_allowance_s`` (TurtleBot3: 0.1 m within 10 s)."""

    def __init__(self, required_movement_m: float = 0.1, time_allowance_s: float = 10.0) -> None:
        if required_movement_m <= 0 or time_allowance_s <= 0:
            raise ValueError("ProgressChecker: movement and time allowance must be > 0")
        self.required_movement_m = required_movement_m
        self.time_allowance_s = time_allowance_s
        self._t0: float | None = None
        self._xy0 = np.zeros(2)

    def reset(self, t: float | None = None, xy: tuple[float, float] | None = None) -> None:
        """Forget the baseline; with ``t`` and ``xy`` start a new one there."""
        self._t0 = t
        if xy is not None:
            self._xy0 = np.asarray(xy[:2], dtype=float)

    def check(self, t: float, pose: tuple[float, float, float] | np.ndarray) -> bool:
        """False once the robot has been stuck for longer than the allowance."""
        xy = np.asarray(pose[:2], dtype=float)
        if self._t0 is None or np.hypot(*(xy - self._xy0)) > self.required_movement_m:
            self._t0, self._xy0 = t, xy
            return True
        return (t - self._t0) <= self.time_allowance_s

    def stuck_since(self) -> float | None:
        """Time of the last progress pose (None before the first check)."""
        return self._t0


@dataclass(frozen=True)
class OscillationParams:
    """When turning back and forth counts as oscillation."""

    window_s: float = 10.0
    """Look-back window."""
    min_flips: int = 6
    """Direction changes of the yaw-rate command within the window."""
    min_turn_radps: float = 0.3
    """Only commands turning at least this fast have a direction."""
    max_net_motion_m: float = 0.3
    """Oscillation only while the robot's net displacement over the window stays below this."""


class OscillationDetector:
    """Flags a robot that keeps flipping its turning direction without getting anywhere."""

    def __init__(self, params: OscillationParams | None = None) -> None:
        self.params = params or OscillationParams()
        self._hist: deque[tuple[float, float, float, int]] = deque()
        self._last_sign = 0

    def reset(self) -> None:
        self._hist.clear()
        self._last_sign = 0

    def update(self, t: float, pose: tuple[float, float, float] | np.ndarray, w_cmd: float) -> bool:
        """Record one command; True when the last window shows oscillation."""
        p = self.params
        sign = 0 if abs(w_cmd) < p.min_turn_radps else int(np.sign(w_cmd))
        flip = int(sign != 0 and self._last_sign != 0 and sign != self._last_sign)
        if sign != 0:
            self._last_sign = sign
        self._hist.append((t, float(pose[0]), float(pose[1]), flip))
        while self._hist and self._hist[0][0] < t - p.window_s:
            self._hist.popleft()
        if t - self._hist[0][0] < 0.9 * p.window_s:
            return False
        flips = sum(h[3] for h in self._hist)
        net = np.hypot(self._hist[-1][1] - self._hist[0][1], self._hist[-1][2] - self._hist[0][2])
        return flips >= p.min_flips and net < p.max_net_motion_m
