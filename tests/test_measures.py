"""The summary figures both models are measured by (rodmodel.measures), on shapes whose
figures are known in closed form."""

import math

import numpy as np
import pytest

from rodmodel.measures import feet, rolling_per_turn
from rodmodel.scene import builtin_scene

SCENE = builtin_scene("light-angle")  # flat ground: ground coordinates are lab x, y
R = SCENE.rod.radius


def _arc(rho, half_length, m=2001):
    """A planar arc of radius rho lying on the ground, its middle's tangent along x:
    arc lengths s (m,) from the middle and centreline (m, 3)."""
    s = np.linspace(-half_length, half_length, m)
    x = np.stack([rho * np.sin(s / rho), rho * (1 - np.cos(s / rho)), np.full(m, R)], axis=1)
    return s, x


def test_feet_of_an_arc_standing_on_two_points():
    """Loads at +-s_f only: the feet are s_f from the middle, their tangent turned s_f / rho
    from square to a rolling along the arc's axis of symmetry (y)."""
    rho, s_f = 3.2e-3, 2.9e-3
    s, x = _arc(rho, 6.5e-3)
    load = np.zeros(len(s))
    for side in (-1, 1):
        load[np.argmin(np.abs(s - side * s_f))] = 1.0
    f = feet(x, load, np.array([0.0, 1.0]), SCENE)
    assert f["feet_distance"] == pytest.approx(s_f, rel=1e-3)
    assert f["feet_turn"] == pytest.approx(s_f / rho, rel=1e-3)
    assert f["feet_rolling_per_turn"] == pytest.approx(R * math.cos(s_f / rho), rel=1e-3)
    # the rolling direction's sign, and the load's scale, change nothing
    g = feet(x, 7.0 * load, np.array([0.0, -2.0]), SCENE)
    assert g["feet_turn"] == pytest.approx(f["feet_turn"], rel=1e-12)


def test_feet_of_an_arc_under_a_uniform_load():
    """A uniform load over |s| < s0: the mean |cos| of the tangent's turn is
    rho sin(s0 / rho) / s0, the mean distance s0 / 2."""
    rho, s0 = 3.2e-3, 3.5e-3
    s, x = _arc(rho, 6.5e-3)
    load = np.where(np.abs(s) <= s0, 1.0, 0.0)
    f = feet(x, load, np.array([0.0, 1.0]), SCENE)
    mean_cos = rho * math.sin(s0 / rho) / s0
    assert f["feet_rolling_per_turn"] == pytest.approx(R * mean_cos, rel=2e-3)
    assert f["feet_turn"] == pytest.approx(math.acos(mean_cos), rel=2e-3)
    assert f["feet_distance"] == pytest.approx(s0 / 2, rel=2e-3)


def test_feet_are_undefined_off_the_ground_or_without_a_direction():
    s, x = _arc(3.2e-3, 6.5e-3, m=21)
    for load, direction in ((np.zeros(21), [0.0, 1.0]), (np.ones(21), [0.0, 0.0])):
        f = feet(x, load, np.array(direction), SCENE)
        assert all(math.isnan(v) for v in f.values())
    assert math.isnan(rolling_per_turn(1e-3, 0.0))
    assert rolling_per_turn(-2e-3, -4.0) == pytest.approx(0.5e-3)
