"""The locomotion modes of the paper's catalogue go the way DESIGN.md says (rod model,
coarse settings: 16 elements, short runs). Backward rolling's direction before and after its
reversal is asserted on the rod model's run against the stored 3D track, in
test_compare_tracks.py (the same 5 s run would otherwise be made twice)."""

import math

import pytest

from rodmodel import simulate
from rodmodel.scene import builtin_scene, with_updates

# the light scenes all run 1.2 s: equal durations share one compiled solver (the
# chunk length follows the duration), and 1.2 s is long enough for the 90 deg
# instability to show from round-off (it self-starts at ~0.65 s)
FAST = {"rod_model.n_elements": 16, "run.stop_when_steady": False}
LIGHT_RUN = {"run.duration": "1.2 s"}


def run(name, **updates):
    return simulate(with_updates(builtin_scene(name), {**FAST, **updates}), budget=False)


@pytest.fixture(scope="module")
def light60():
    return run("light-angle", **LIGHT_RUN)


def test_rolls_toward_the_light(light60):
    m = light60.measures
    # light comes from +y: the rod rolls toward +y (its concave side faces the light)
    assert m["rolling_direction"][1] > 0.99
    assert m["steady_velocity"] > 0
    x = light60.x[-1]
    assert x[[0, -1], 1].mean() > x[len(x) // 2, 1]  # concave toward +y


@pytest.mark.xfail(strict=True, reason=(
    "known discrepancy with DESIGN/paper: in the rod model the symmetric state under light "
    "from straight above is unstable (the lifted ends raise the CM above the mid section's "
    "axis, and the Kelvin-Voigt lag lets it tip); round-off alone starts it rolling after "
    "~0.65 s (growth ~50/s). The 3D reference agrees that the state is unstable "
    "(test_compare.test_light_from_above_is_unstable_in_both_models, slow): a 0.5 mm/s "
    "push grows to ~25 mm/s within 0.2 s in both models."))
def test_light_from_above_does_not_self_start(light60):
    r90 = run("light-angle", **LIGHT_RUN, **{"light.angle": "90 deg"})
    assert abs(r90.measures["steady_velocity"]) < 0.01 * light60.measures["steady_velocity"]


def test_climbs_the_slope():
    r = run("phototropic-incline", **LIGHT_RUN)
    d = r.measures["displacement"]
    assert d[1] > 0 and r.measures["steady_velocity"] > 0  # +y is uphill


def test_partial_light_steers():
    full = run("phototropic-flat", **LIGHT_RUN)
    part = run("steering", **LIGHT_RUN)
    assert abs(full.measures["heading_change"]) < math.radians(0.5)
    # the lit 2/3 (from the -x end) rolls, the dark third lags: it turns clockwise seen
    # from above (negative heading change), as in the paper's Fig. 6
    assert part.measures["heading_change"] < -math.radians(2)


def test_heat_below_after_push_rolls_toward_the_convex_side():
    r = run("heat-push", **{"run.duration": "1.2 s"})
    assert r.measures["displacement"][1] > 0  # pushed toward +y, keeps rolling there
    assert r.measures["steady_velocity"] > 0
    # convex side leads: the middle of the rod is ahead (+y) of its ends
    x = r.x[-1]
    assert x[len(x) // 2, 1] > x[[0, -1], 1].mean()

