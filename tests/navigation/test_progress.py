"""navigation.progress: Nav2 progress-checker semantics and oscillation detection."""

import numpy as np
import pytest

from navigation.progress import OscillationDetector, OscillationParams, ProgressChecker


def test_progress_checker_hand_timeline():
    pc = ProgressChecker(0.1, 10.0)
    assert pc.check(0.0, (0.0, 0.0, 0.0))  # baseline
    assert pc.check(9.9, (0.09, 0.0, 0.0))  # 9 cm: not yet progress, but within the window
    assert pc.check(10.0, (0.0, 0.05, 0.0))
    assert not pc.check(10.05, (0.0, 0.0, 0.0))  # 10.05 s without 10 cm of movement
    assert pc.check(10.1, (0.11, 0.0, 0.0))  # moved 11 cm: new baseline at t = 10.1
    assert pc.stuck_since() == 10.1
    assert pc.check(20.0, (0.11, 0.0, 0.0)) and not pc.check(20.2, (0.11, 0.0, 0.0))


def test_progress_checker_reset_and_validation():
    pc = ProgressChecker()
    pc.check(0.0, (0.0, 0.0, 0.0))
    pc.reset()
    assert pc.check(50.0, (0.0, 0.0, 0.0))  # a fresh baseline, not a failure
    with pytest.raises(ValueError):
        ProgressChecker(0.0, 10.0)


def test_oscillation_detector_flags_turning_back_and_forth_in_place():
    det = OscillationDetector(OscillationParams(window_s=10.0, min_flips=6))
    flagged = [
        det.update(0.1 * k, (0.0, 0.0, 0.0), 0.5 if (k // 5) % 2 else -0.5) for k in range(120)
    ]
    # a flip every 0.5 s: 6 flips need 3 s, but the window must be ~full (9 s) before judging
    assert not any(flagged[:89]) and all(flagged[95:])


def test_oscillation_detector_ignores_weaving_that_makes_progress_and_small_corrections():
    det = OscillationDetector()
    weave = [
        det.update(0.1 * k, (0.02 * k, 0.0, 0.0), 0.5 if (k // 5) % 2 else -0.5) for k in range(150)
    ]
    assert not any(weave)  # 0.2 m/s net: 2 m over the window
    det.reset()
    small = [det.update(0.1 * k, (0.0, 0.0, 0.0), 0.1 * np.sin(k)) for k in range(150)]
    assert not any(small)  # |w| below 0.3 rad/s has no direction
