"""Cross-model consistency on heat from below with a push (Fig. 7): both models on the
catalogue scene as shipped, cut short, the 3D model on a reduced mesh (16 around, 1 ring,
18 layers: 576 hex, ~1/3 of the coarse preset's). Mesh error of the reduced mesh against
coarse: arch rise at 0.4 s 3.6%, push response at 0.45 s 0.4%, travel over 0.6-0.7 s
0.5%, spin 1.2%, radius of curvature 4.0%; rod model 20 -> 40 elements < 0.3%. A
tolerance = the measured rod/3D-coarse difference + the reduced mesh's error, rounded
up; the numbers below are rod / 3D reduced / 3D coarse, rod model at 20 elements with
the 3D model's contact law and atol 1e-4, the 3D model with the depth to the sections'
surface (2026-12-14; the reference-disk numbers of 2026-12-13 in brackets). Both
models' tips sink into the same penalty
foundation where the arch stands on them (71 um in the rod model): the rise grows as the
penalty stiffens (rod: 1.240 / 1.257 / 1.269 mm at contact_penetration 2e-3 / 1e-3 /
5e-4 R), like for like in both models.
"""

import pytest

from test_compare import _both


def test_heat_push_arches_and_takes_the_push_as_in_3d():
    """0.45 s: the hot plate arches the rod (0-0.4 s: it stands on its ends) and the push
    at 0.4 s starts tipping it toward +y. Rise of the mass centre at 0.4 s 1.240 / 1.220
    / 1.265 mm (+1.6% against the reduced mesh, -2.0% against coarse plus the reduced
    mesh's 3.6%: tolerance 6%; [1.240 / 1.195 / 1.239]; before 2026-12-13 the rod's load
    was linear in the penetration and its tips sank 0.15 mm: 1.184); sideways travel at
    0.45 s 0.605 / 0.601 / 0.604 mm (+0.7%, +0.2%: tolerance 3%; rod and reduced mesh
    re-measured 2026-12-23, the rod read 0.600 on 2026-12-14; [0.605 / 0.600 / 0.603];
    0.594 at atol 1e-6, the push response is the most tolerance-sensitive number
    here). What follows (the fall and the rolling toward the convex side) is the
    slow test below: the fall is where the 3D model's steps are smallest (~4 of its 7
    minutes on the 2-core machine)."""
    (rod, rod_at), (fem, fem_at) = _both("heat-push", 0.45, "16x1x18")
    rise = [at(0.4)[2] - at(0.0)[2] for at in (rod_at, fem_at)]
    assert min(rise) > 0.5e-3  # arched: standing on its ends
    assert abs(rise[0] / rise[1] - 1) < 0.06
    side = [at(0.45)[1] for at in (rod_at, fem_at)]
    assert min(side) > 0.2e-3 and abs(side[0] / side[1] - 1) < 0.03


@pytest.mark.slow
def test_heat_push_arches_tips_over_and_rolls_as_in_3d():
    """heat-push (Fig. 7), 0.7 s: the hot plate arches the rod (0-0.4 s), the push at
    0.4 s tips it over, and it rolls toward +y (its convex side). Rise of the mass centre
    at 0.4 s as above (tolerance 6%); travel over 0.6-0.7 s 0.430 / 0.424 / 0.422 mm
    (+1.5%, +2.0%: tolerance 3%; [0.430 / 0.424 / 0.422]); spin rate -4.29 / -4.08 /
    -4.03 rad/s (+5.3%, +6.5% plus the reduced mesh's 1.2%: tolerance 8%; [-4.29 /
    -4.08 / -4.16, tolerance 6%]); radius of curvature 144.8 / 147.6 / 141.9 mm (-1.9%,
    +2.0% plus 4.0%: tolerance 6%; [144.8 / 148.9 / 143.7]). Not compared: the fall
    itself (0.45-0.55 s), where the rod model's rod bounces back 0.3 mm that the 3D
    one does not (its mean velocity over 0.7 s is 6.43 against 7.85 / 8.02 mm/s,
    -18%; [7.75])."""
    (rod, rod_at), (fem, fem_at) = _both("heat-push", 0.7, "16x1x18")
    rise = [at(0.4)[2] - at(0.0)[2] for at in (rod_at, fem_at)]
    assert min(rise) > 0.5e-3  # arched: standing on its ends
    assert abs(rise[0] / rise[1] - 1) < 0.06
    travel = [at(0.7)[1] - at(0.6)[1] for at in (rod_at, fem_at)]
    assert min(travel) > 0.2e-3  # rolling on toward +y after the push
    assert abs(travel[0] / travel[1] - 1) < 0.03
    assert abs(rod["spin_rate"] / fem["spin_rate"] - 1) < 0.08
    assert abs(rod["radius_of_curvature"] / fem["radius_of_curvature"] - 1) < 0.06
