"""The rod model against 3D runs stored as tracks (validation/reference_3d.toml): the
rods that do not settle (the 19 mm rod curls and folds; the steering rod turns while it
curls on), compared along the way instead of by a steady speed."""

import functools
import math

import pytest


def test_the_rod_model_curls_and_folds_as_the_stored_3d_19mm_rod_does():
    """The 19 mm rod under light at 60 deg: in 3D (validation/reference_3d.toml, its
    point's track) it rolls, keeps curling in the ground plane and, at ~3.9 s, folds
    into a U standing on its middle. The rod model, run the same time from rest:
    - before the fold (to 3 s) it rolls the same distance to 10% and curls in by the
      same amount to 15%: the coarse 3D mesh is itself 4-7% from its mesh limit in
      steady speed (8 mm: 4.3%, 13 mm: 7.2%; README), and the rod model's friction
      regularisation moves its curl at 3 s by ~6% (slip speed 2 -> 0.5 mm/s: 4.54 ->
      4.28 mm);
    - it folds too, its chord passing half-way within 20% of the 3D's time: the same
      regularisation moves the rod model's fold from 4.1 to 5.1 s (slip speed 4 to
      0.5 mm/s), 24%.
    Measured 2026-12-15: distance 4.0%, curl 10.2%, half-way 4.52 against 3.92 s.
    A rod model that did not curl in the plane, or did not fold, fails both."""
    import numpy as np

    from rodmodel.scene import builtin_scene, with_updates
    from validation.reference import reference_for
    from validation.report import rod_along_track

    scene = with_updates(builtin_scene("light-angle"), {"rod.length": "19 mm"})
    ref = reference_for(scene)
    assert ref is not None and ref.track is not None
    d = rod_along_track(scene, ref.track)
    assert d["until"] == pytest.approx(ref.track["time"][-1])
    sr = {k: np.asarray(v) for k, v in d["series"].items()}
    pre = sr["time"] <= 3.0 + 1e-9
    dist = np.max(np.abs(sr["distance"] - sr["reference_distance"])[pre])
    chord = np.max(np.abs(sr["chord"] - sr["reference_chord"])[pre])
    end = np.flatnonzero(pre)[-1]
    assert dist / sr["reference_distance"][end] < 0.10
    assert chord / (19e-3 - sr["reference_chord"][end]) < 0.15
    assert sr["reference_chord"][-1] < 0.5 * 19e-3  # the 3D track holds the fold
    assert d["half_time"] == pytest.approx(d["reference_half_time"], rel=0.20)


@functools.lru_cache(maxsize=1)
def _steering_along_the_3d_track(until: float = 3.0):
    """The rod model's steering run (Fig. 6) against the stored 3D track to ``until``
    (validation/reference_3d.toml: coarse mesh, 5 s), and its series (SI arrays)."""
    import numpy as np

    from rodmodel.scene import builtin_scene
    from validation.reference import reference_for
    from validation.report import rod_along_track

    scene = builtin_scene("steering")
    ref = reference_for(scene)
    assert ref is not None and ref.drifting and "heading" in ref.track
    track = {k: v[ref.track["time"] <= until + 1e-9] for k, v in ref.track.items()}
    d = rod_along_track(scene, track)
    return d, {k: np.asarray(v) for k, v in d["series"].items()}


def _at(series, key, t):
    import numpy as np

    return series[key][int(np.argmin(np.abs(series["time"] - t)))]


def test_the_rod_model_rolls_and_starts_turning_as_the_stored_3d_steering_rod_does():
    """Fig. 6 (only the first 2/3 of the rod lit), 3 s from rest, against the stored 3D
    track. What agrees: the distance rolled to 10% (measured 5.2%; the coarse 3D mesh
    is itself 4-7% from its mesh limit in steady speed, README); both turn clockwise
    seen from above, the rod model by 5.85 / 8.71° at 0.5 / 1 s against 6.58 /
    10.72° in 3D; and how far it has curled in at 1 s to 15% (1.30 against 1.23 mm:
    +6%). What does not (the turn after ~1.5 s) is the expected failure below."""
    d, sr = _steering_along_the_3d_track()
    assert d["until"] == pytest.approx(3.0)
    assert d["distance"] < 0.10
    for t in (0.5, 1.0):
        rod, ref = (math.degrees(_at(sr, k, t)) for k in ("heading", "reference_heading"))
        assert ref < -5.0 and rod < -5.0  # clockwise, and by degrees, in both
    curl = [13e-3 - _at(sr, k, 1.0) for k in ("chord", "reference_chord")]
    assert abs(curl[0] / curl[1] - 1) < 0.15


@pytest.mark.xfail(strict=True, reason="known discrepancy (README, Known discrepancies: "
                   "Steering): after ~1.5 s the rod model's lit end slows below its unlit "
                   "end and its turn goes back, where the 3D rod turns on")
def test_the_rod_model_turns_on_as_the_stored_3d_steering_rod_does():
    """Heading at 3 s within 30% of the 3D rod's (the rod model's friction
    regularisation alone moves its 5 s heading by 27%: slip speed 2e-3 -> 1e-4, -6.48
    -> -8.25°). Measured 2026-12-15: -9.74° against -18.20° (-47%); the chord at 3 s
    10.38 against 11.27 mm."""
    d, _ = _steering_along_the_3d_track()
    assert abs(d["heading"] / d["reference_heading"] - 1) < 0.30
