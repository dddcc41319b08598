"""navigation.limits: TurtleBot3 numbers in, validated limits out (no robots import needed)."""

import pytest

from navigation.limits import KinematicLimits
from robots.spec import TurtleBot3Spec


def test_defaults_are_the_burger_and_from_spec_matches():
    assert KinematicLimits() == KinematicLimits.from_spec(TurtleBot3Spec.burger())
    w = KinematicLimits.from_spec(TurtleBot3Spec.waffle_pi())
    assert (w.max_v, w.max_w, w.acc_v, w.acc_w, w.radius_m) == (0.26, 1.82, 2.5, 3.2, 0.15)


def test_from_numbers_and_validation():
    lim = KinematicLimits.from_numbers(0.1, 1.0, 1.0, 2.0, 0.2)
    assert (lim.max_v, lim.max_w, lim.acc_v, lim.acc_w, lim.radius_m, lim.min_v) == (
        0.1,
        1.0,
        1.0,
        2.0,
        0.2,
        0.0,
    )
    with pytest.raises(ValueError, match="max_w"):
        KinematicLimits(max_w=0.0)
    with pytest.raises(ValueError, match="min_v"):
        KinematicLimits(max_v=0.1, min_v=0.2)


def _turn_time(lim: KinematicLimits, angle: float, tol: float, **kw) -> tuple[float, float]:
    """Seconds until a turn by ``angle`` at 10 Hz (the command one period late, as on the
    robot) stays within ``tol`` and has stopped; and the largest overshoot (rad)."""
    yaw, w, t, over = 0.0, 0.0, 0.0, 0.0
    while t < 20.0:
        err = angle - yaw
        if abs(err) <= tol and abs(w) < 0.05:
            return t, over
        cmd = lim.turn_rate(err, w, 0.1, **kw)
        for _ in range(10):  # first-order acceleration limit, as the simulator
            w += min(max(cmd - w, -lim.acc_w * 0.01), lim.acc_w * 0.01)
            yaw += w * 0.01
        over = max(over, yaw - angle)
        t += 0.1
    return t, over


def test_a_turn_in_place_runs_at_the_cap_and_stops_on_the_target():
    lim = KinematicLimits()
    t, over = _turn_time(lim, 2.0, 0.05, max_w=1.0)
    # 2 rad at 1.0 rad/s, plus speeding up and braking at half of 3.2 rad/s^2
    assert 2.0 < t <= 2.0 + 1.0 / 3.2 + 1.0 / 1.6 + 0.3
    assert over <= 0.05
    # a small correction (the final turn onto a face) takes a few periods, not seconds
    t_small, over_small = _turn_time(lim, 0.08, 0.02, max_w=1.0)
    assert t_small <= 0.5 and over_small <= 0.02
    assert lim.turn_rate(0.0, 0.0, 0.1) == 0.0
    assert abs(lim.turn_rate(3.0, 0.0, 0.1)) == pytest.approx(0.32)  # acceleration limit
    with pytest.raises(ValueError, match="brake_fraction"):
        lim.turn_rate(1.0, 0.0, 0.1, brake_fraction=0.0)


def test_the_fast_turn_beats_the_proportional_tail():
    from navigation.recovery import rotate_command

    lim = KinematicLimits()

    class _Old:
        def turn_rate(self, err, w, dt, max_w=None):
            return rotate_command(err, w, lim, dt, max_w)

        acc_w = lim.acc_w

    t_new, _ = _turn_time(lim, 1.0, 0.05, max_w=1.0)
    t_old, _ = _turn_time(_Old(), 1.0, 0.05, max_w=1.0)  # type: ignore[arg-type]
    assert t_new <= t_old - 0.4
