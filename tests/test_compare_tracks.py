"""The rod model against 3D runs stored as tracks (validation/reference_3d.toml): the
rods that do not settle (the 19 mm rod curls and folds; the steering rod turns while it
curls on; the backward-rolling rod reverses), compared along the way instead of by a
steady speed."""

import functools
import math

import pytest


def _along_the_stored_3d_track(scene, until: float | None = None):
    """The rod model run from rest against the stored 3D track of the scene's physics
    (validation/reference_3d.toml), to the track's end or ``until`` (s): (the 3D point,
    the rod model's result, validation.compare.track_difference's result, its series
    as SI arrays)."""
    import numpy as np

    from validation.compare import track_difference
    from validation.reference import reference_for
    from validation.report import rod_run_for_track

    ref = reference_for(scene)
    assert ref is not None and ref.track is not None
    track = ref.track if until is None else {
        k: v[ref.track["time"] <= until + 1e-9] for k, v in ref.track.items()}
    r = rod_run_for_track(scene, track)
    d = track_difference(r.t, r.x, r.scene, track)
    assert d["until"] == pytest.approx(track["time"][-1])
    return ref, r, d, {k: np.asarray(v) for k, v in d["series"].items()}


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

    scene = with_updates(builtin_scene("light-angle"), {"rod.length": "19 mm"})
    _, _, d, sr = _along_the_stored_3d_track(scene)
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
    from rodmodel.scene import builtin_scene

    ref, _, d, series = _along_the_stored_3d_track(builtin_scene("steering"), until)
    assert ref.drifting and "heading" in ref.track
    return d, series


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


def test_the_rod_model_rolls_reverses_and_curls_as_the_stored_3d_backward_rolling_rod_does():
    """Fig. 8 (backward-rolling), 5 s from rest, against the stored 3D track (reduced
    mesh 16x1x18, validation/reference_3d.toml): heat arches the rod, the 0.4 s push
    tips it toward +y, and level light from the right at 2 s bends it into a U that
    slows, reverses and rolls back toward -y. Tolerances: the measured difference plus
    the reduced mesh's largest error against coarse on this rod (4.0%, heat-push:
    test_compare_heat.py), rounded up; the rod model moves by <= 0.3% from 20 to 40
    elements on every number here. Measured 2026-12-23 (rod / 3D):
    - distance rolled, its largest difference over the 3D's at 5 s: 4.5% (tolerance
      10%; most of it the fall after the push, where the rod model's rod bounces back,
      test_compare_heat.py: 11.90 / 13.05 mm at 2 s);
    - the U's curl (rod length minus chord), its largest difference: 6.0% (tolerance
      12%);
    - the reversal, where the distance peaks: 4.1 / 4.2 s (the track's 0.1 s
      resolution; tolerance 0.2 s), at 30.13 / 30.98 mm;
    - the speed over the last 0.5 s, back toward the start: -0.398 / -0.435 mm/s
      (-8.6%, the 3D rod still speeding up; tolerance 15%).
    - its own direction (DESIGN.md's catalogue): toward +y over 1-2 s (heat and the
      push), toward -y over the last 0.5 s (light from the right and residual heat).
    A rod model that did not reverse, or curled another way, fails."""
    import numpy as np

    from rodmodel.scene import builtin_scene

    ref, run, d, sr = _along_the_stored_3d_track(builtin_scene("backward-rolling"))
    t, y = run.t, run.x.mean(axis=1)[:, 1]
    v = np.gradient(y, t)
    assert np.mean(v[(t > 1.0) & (t < 2.0)]) > 0  # heat + push: rolls right (+y)
    assert np.mean(v[t > 4.5]) < 0  # light from the right + residual heat: rolls left
    assert ref.drifting and ref.mesh == "16x1x18"
    assert d["until"] == pytest.approx(5.0)
    assert d["distance"] < 0.10
    assert d["curl"] < 0.12
    peaks = [sr["time"][np.argmax(sr[k])] for k in ("distance", "reference_distance")]
    assert 3.5 < peaks[1] < 4.5  # the 3D rod reverses well after the light (2 s)
    assert abs(peaks[0] - peaks[1]) <= 0.2 + 1e-9
    assert d["reference_speed"] < 0 and d["speed"] < 0  # rolling back toward the start
    assert abs(d["speed"] / d["reference_speed"] - 1) < 0.15
