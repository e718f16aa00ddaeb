"""Cross-model consistency, and `stimroll compare` as a user runs it."""

import json
import math

import pytest

from rodmodel.cli import main

# a short stiff unlit cylinder rolling down a 0.3 rad incline: both models must give the
# rigid-body rolling acceleration (2/3) g sin(incline) (each is tested against it alone,
# within 2% (rod) and 3% (fem3d)); 4 ms, coarse mesh.
SETS = ["rod.length='4 mm'", "rod.diameter='2 mm'", "rod.density=1000.0",
        "rod.youngs_modulus='10 MPa'", "rod.poisson_ratio=0.3", "damping.time=1e-3",
        "ground.incline=0.3", "ground.friction=0.5", "run.output_interval=0.001",
        "run.duration=0.004", "run.stop_when_steady=false", "rod_model.n_elements=8",
        "rod_model.slip_speed=0.005"]


def test_compare_unlit_incline_both_models_agree(tmp_path, capsys):
    scene_file = tmp_path / "incline.toml"
    scene_file.write_text('name = "incline"\n')
    args = ["compare", str(scene_file), "--mesh", "coarse", "--out", str(tmp_path / "c"),
            "--quiet"]
    for s in SETS:
        args += ["--set", s]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "steady_velocity" in out and "fem3d" in out
    table = json.loads((tmp_path / "c" / "compare.json").read_text())
    rows = table["rows"]
    # the mean velocity over 4 ms starting from rest: 1/2 (2/3) g sin(0.3) t
    expected = 0.5 * (2 / 3) * 9.81 * math.sin(0.3) * 0.004
    for model in ("rod", "fem3d"):
        assert abs(rows["mean_velocity"][model] / expected - 1) < 0.06
    # tolerance: the sum of the two models' own errors against the closed form (2% + 3%)
    # plus the contact settling at the start, which the two models resolve differently
    assert abs(rows["mean_velocity"]["relative_difference"]) < 0.06
    # rolling without slip moves the rod R per radian of spin; a straight rod stands on
    # its whole length under its uniform weight: feet at L/4 from the middle, square to
    # the rolling direction (the tolerances of the velocities above)
    for model in ("rod", "fem3d"):
        assert rows["rolling_per_turn"][model] == pytest.approx(1e-3, rel=0.06)
        assert rows["feet_distance"][model] == pytest.approx(1e-3, rel=0.06)
        assert rows["feet_turn"][model] < math.radians(1.0)
    # both power budgets are reported: unlit, nothing drives; the ground does work
    for model in ("rod", "fem3d"):
        assert rows["power_stimulus"][model] == 0.0
        assert rows["power_viscous"][model] >= 0.0
    assert (tmp_path / "c" / "compare.png").stat().st_size > 0


@pytest.mark.slow
def test_light_from_above_is_unstable_in_both_models():
    """Light from straight above (90 deg) on the light-angle rod, a 0.5 mm/s push
    across it at 0.15 s: in both models the push grows (the symmetric lit state is
    unstable), so the rod model's self-start at 90 deg (the strict xfail in
    test_catalogue) is shared by the 3D reference, not an artefact of the rod
    reduction. Measured (2026-12-14): CM speed 0.91 -> 27.4 mm/s from 0.2 to 0.35 s
    (rod model; the push on the 0.15 s output had made its state NaN until the fix of
    that day), 0.44 -> 23.3 mm/s (fem3d coarse with the depth to the sections'
    surface, ~7 min on the 2-core machine beside another run; 0.50 -> 24.5 with the
    reference-disk depth)."""
    import numpy as np

    from fem3d.simulate import simulate as simulate_fem
    from rodmodel.measures import mass_centre
    from rodmodel.scene import load_scene, scene_from_dict, scene_to_dict
    from rodmodel.simulation import simulate as simulate_rod

    sd = scene_to_dict(load_scene("light-angle"), units=False)
    sd["stimulus"][0]["elevation"] = math.pi / 2
    sd["push"] = [{"start": 0.15, "duration": 0.01, "delta_v": [0.0, 5e-4, 0.0]}]
    sd["run"].update({"duration": 0.35, "stop_when_steady": False, "output_interval": 0.01})
    scene = scene_from_dict(sd)

    def speed(res, t):
        cm = mass_centre(res.x)
        i = int(np.argmin(np.abs(res.t - t)))
        return abs(cm[i, 1] - cm[i - 5, 1]) / (res.t[i] - res.t[i - 5])

    for res in (simulate_rod(scene), simulate_fem(scene, mesh="coarse")):
        assert speed(res, 0.35) > 10 * max(speed(res, 0.2), 5e-4 / 10)
        assert speed(res, 0.35) > 10 * 5e-4  # far beyond the push


# ------------------------------------------------- light (heat below: test_compare_heat.py)
# Both models on the catalogue scene as shipped, cut short; the 3D model on a reduced
# mesh (16 around, 1 ring: 1/3-1/4 of the coarse preset's hexes). What each tolerance holds
# (rod model at its default 20 elements; 3D reduced mesh / coarse preset; 2-core machine):
#   mesh error of the reduced mesh (16x1x10) against coarse: phototropic-flat travel
#   over 0.1-0.2 s 3.7%, v/omega at 0.2 s 0.4% (2026-12-23, depth to the sections'
#   surface; 16x1x14: 3.4%, 0.4%). Coarse against medium on the light-driven
#   start: 1.0% (validation.pareto --model fem3d, light-angle, 0.1-0.2 s). Rod model
#   20 -> 40 elements: < 0.3% on every quantity here.
#   measured model differences (rod against 3D coarse): in the docstrings.
# A tolerance = the model difference + the reduced mesh's error, rounded up.


def _both(name: str, duration: float, mesh: str):
    import numpy as np

    from fem3d.simulate import simulate as simulate_fem
    from rodmodel.measures import mass_centre
    from rodmodel.scene import load_scene, with_updates
    from rodmodel.simulation import simulate as simulate_rod

    scene = with_updates(load_scene(name), {"run.duration": duration,
                                            "run.stop_when_steady": False})
    out = []
    for res in (simulate_rod(scene), simulate_fem(scene, mesh=mesh)):
        # bound now: a closure over the loop's variables would read the last model's
        # path for both (it did until 2026-12-13, and compared the 3D model with itself)
        def at(t, cm=mass_centre(res.x), times=res.t):
            return cm[int(np.argmin(np.abs(times - t)))]

        out.append((res.measures, at))
    return out


def test_phototropic_start_agrees_with_the_3d_model():
    """phototropic-flat (Fig. 4), 0.2 s from rest, the 3D model on a reduced mesh (16
    around, 1 ring, 10 layers: 320 hex, 1/4.4 of coarse). Travel over 0.1-0.2 s, past
    the light's 0.05 s ramp and the first creep into the bend: rod / 3D reduced / 3D
    coarse 1.528 / 1.386 / 1.439 mm (+10.2% against the reduced mesh; +6.2% against
    coarse plus the reduced mesh's 3.7%: 9.9%, rounded up: tolerance 12%; 3D with the
    depth to the sections' surface; 2026-12-23, coarse 2026-12-14; 14 layers gave
    1.390, its 3D run 146 s against 10 layers' 111 s, side by side). The travel
    from rest differs more, 2.75 / 2.36 mm at 0.2 s (+17%, not asserted): the rod model
    creeps into its bend faster while the light comes on (finite-strain Kelvin-Voigt of
    the strongly lit 3D material, README "Known discrepancies"). Distance rolled per
    radian v / omega 0.3558 / 0.3546 / 0.3532 mm (0.3%, tolerance 2%: the kinematics of
    rolling on the ground, which the two models must share). Rod model at 20 elements,
    atol 1e-4 (40 elements: travel 1.526, v / omega 0.3562)."""
    (rod, rod_at), (fem, fem_at) = _both("phototropic-flat", 0.2, "16x1x10")
    for m, at in ((rod, rod_at), (fem, fem_at)):
        assert at(0.2)[1] > 1e-3  # toward the light (+y: the light's azimuth 0 side)
        assert abs(at(0.2)[0]) < 1e-6 and abs(m["heading_change"]) < 1e-6
        assert m["spin_rate"] < 0  # rolling, not sliding: the section turns about -x
    travel = [at(0.2)[1] - at(0.1)[1] for at in (rod_at, fem_at)]
    assert abs(travel[0] / travel[1] - 1) < 0.12
    per_radian = [m["steady_velocity"] / -m["spin_rate"] for m in (rod, fem)]
    assert abs(per_radian[0] / per_radian[1] - 1) < 0.02
