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
