"""The stored 3D reference points (validation/reference_3d.toml) and their matching."""

import math

import numpy as np
import pytest

from rodmodel.scene import SceneError, builtin_scene, with_updates
from validation.reference import (DEFAULT_PATH, gap_for, load_gaps, load_points,
                                  reference_for, same_3d_law, same_physics)


def test_every_stored_point_loads_with_its_provenance():
    points = load_points()
    assert points, f"{DEFAULT_PATH} holds no points"
    for p in points:
        # an unstable point (its 3D rod ran away) or a drifting one (it kept curling)
        # gives no velocity and says so; a drifting one gives its track instead
        assert (p.steady_velocity > 0) if p.has_velocity else (
            math.isnan(p.velocity) and not p.settled
            and ("runs away" if p.unstable else "drifting") in p.label())
        if p.drifting:
            assert p.track["time"][0] == 0 and len(p.track["chord"]) == len(p.track["time"])
        assert p.hex > 0 and p.date and p.command
        assert p.mesh in p.label()


def test_same_physics_ignores_numerics_not_physics():
    a = builtin_scene("light-angle")
    numerics = with_updates(a, {"rod_model.n_elements": 7, "run.duration": "0.3 s",
                                "fem3d.mesh": "fine"})
    assert same_physics(a, numerics)
    tilted = with_updates(a, {"light.angle": a.stimulus[0].elevation * (1 + 1e-6)})
    assert not same_physics(a, tilted)
    assert not same_physics(a, with_updates(a, {"rod.diameter": "0.6 mm"}))


def test_reference_for_takes_the_finest_settled_run_of_a_point():
    import dataclasses

    scene = builtin_scene("light-angle")
    points = load_points()
    same = [p for p in points if same_physics(p.scene, scene) and same_3d_law(p.scene, scene)]
    ref = reference_for(scene, points)
    assert ref is not None and ref.settled
    assert ref.hex == max(p.hex for p in same if p.settled)
    # a finer run that did not settle is not taken over a settled one ...
    finer = dataclasses.replace(ref, hex=10 * ref.hex, settled=False)
    assert reference_for(scene, points + [finer]) is ref
    # ... unless no run of the point settled
    assert reference_for(scene, [finer]) is finer
    # a point of no stored physics (no run at 50 deg) has none
    assert reference_for(with_updates(scene, {"light.angle": "50 deg"}), points) is None
    # a run of the same physics under another 3D law is no reference for this one
    disk = with_updates(scene, {"fem3d.surface_depth": False})
    assert same_physics(disk, scene) and not same_3d_law(disk, scene)
    assert reference_for(scene, [p for p in points if not p.scene.fem3d.surface_depth]) is None
    assert not reference_for(disk, points).scene.fem3d.surface_depth
    # the value held against the rod model: the extrapolated mesh limit where stored,
    # else the run's own
    limit = 1.03 * ref.steady_velocity
    assert dataclasses.replace(ref, extrapolated_velocity=limit).velocity == limit
    assert dataclasses.replace(ref, extrapolated_velocity=math.nan).velocity == ref.steady_velocity


@pytest.mark.parametrize("text, field", [
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\n'
     'steady_velocity = "1 mm"\nsettled = true\nmesh_converged = false\ndate = "d"\n'
     'command = "c"', "steady_velocity"),
    ('scene = "light-angle"\nset = {}\nmesh = "huge"\nhex = 1\n'
     'steady_velocity = "1 mm/s"\nsettled = true\nmesh_converged = false\ndate = "d"\n'
     'command = "c"', "mesh"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\nspeed = 1\n'
     'steady_velocity = "1 mm/s"\nsettled = true\nmesh_converged = false\ndate = "d"\n'
     'command = "c"', "unknown key"),
    ('scene = "light-angle"\nset = { "rod.colour" = 1 }\nmesh = "coarse"\nhex = 1\n'
     'steady_velocity = "1 mm/s"\nsettled = true\nmesh_converged = false\ndate = "d"\n'
     'command = "c"', "rod.colour"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\n'
     'steady_velocity = "1 mm/s"\nextrapolated_velocity = "-1 mm/s"\nsettled = true\n'
     'mesh_converged = false\ndate = "d"\ncommand = "c"', "extrapolated_velocity"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\nunstable = true\n'
     'steady_velocity = "1 mm/s"\nsettled = false\nmesh_converged = false\ndate = "d"\n'
     'command = "c"', "unstable point has no steady"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\nunstable = "yes"\n'
     'settled = false\nmesh_converged = false\ndate = "d"\ncommand = "c"', "unstable"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\n'
     'settled = false\nmesh_converged = false\ndate = "d"\ncommand = "c"', "steady_velocity"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\n'
     'steady_velocity = "1 mm/s"\nradius_of_curvature = "3 mm/s"\nsettled = true\n'
     'mesh_converged = false\ndate = "d"\ncommand = "c"', "radius_of_curvature"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\n'
     'steady_velocity = "1 mm/s"\nradius_of_curvature = "0 mm"\nsettled = true\n'
     'mesh_converged = false\ndate = "d"\ncommand = "c"', "radius_of_curvature"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\ndrifting = true\n'
     'settled = false\nmesh_converged = false\ndate = "d"\ncommand = "c"', "needs its track"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\ndrifting = true\n'
     'unstable = true\nsettled = false\nmesh_converged = false\ndate = "d"\ncommand = "c"',
     "not both"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\ndrifting = true\n'
     'settled = false\nmesh_converged = false\ndate = "d"\ncommand = "c"\n'
     '[point.track]\ntime_s = [0, 1]\ndistance_mm = [0, 1, 2]\nchord_mm = [3, 3]',
     "one value per time"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\ndrifting = true\n'
     'settled = false\nmesh_converged = false\ndate = "d"\ncommand = "c"\n'
     '[point.track]\ntime_s = [1, 0]\ndistance_mm = [0, 1]\nchord_mm = [3, 3]',
     "time_s: must increase"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\ndrifting = true\n'
     'settled = false\nmesh_converged = false\ndate = "d"\ncommand = "c"\n'
     '[point.track]\ntime_s = [0, 1]\ndistance_mm = [0, 1]', "track: a table of exactly"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\ndrifting = true\n'
     'settled = false\nmesh_converged = false\ndate = "d"\ncommand = "c"\n'
     '[point.track]\ntime_s = [0, 1]\ndistance_mm = [0, 1]\nchord_mm = [3, 3]\n'
     'heading_deg = [0, -1, -2]', "one value per time"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\nspin_rate = "5 mm/s"\n'
     'steady_velocity = "1 mm/s"\nsettled = true\nmesh_converged = false\ndate = "d"\n'
     'command = "c"', "spin_rate"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\nspin_rate = 0\n'
     'steady_velocity = "1 mm/s"\nsettled = true\nmesh_converged = false\ndate = "d"\n'
     'command = "c"', "spin_rate"),
    ('scene = "light-angle"\nset = {}\nmesh = "coarse"\nhex = 1\nunstable = true\n'
     'spin_rate = "-1 rad/s"\nsettled = false\nmesh_converged = false\ndate = "d"\n'
     'command = "c"', "spin_rate: the point is unstable"),
])
def test_a_bad_point_is_refused_by_field(tmp_path, text, field):
    _refused_by_field(tmp_path, "point", text, field, load_points)


def _refused_by_field(tmp_path, table, text, field, load):
    """A file of one [[table]] entry with ``text`` fails to ``load`` naming ``field``."""
    path = tmp_path / "ref.toml"
    path.write_text(f"[[{table}]]\n" + text + "\n")
    with pytest.raises(SceneError, match=field):
        load(path)


def test_steady_shapes_of_the_stored_state_and_the_rod_model():
    """validation.compare.steady_shapes on the stored medium state: both steady
    states of this mirror-symmetric scene are mirror-symmetric along the rod (an
    independent check of the profiles' bookkeeping), the 3D chord is the one its run
    recorded, and both rods rest near one radius high where they touch."""
    from pathlib import Path

    from validation.compare import steady_shapes

    state = Path(__file__).parents[1] / "validation" / "states" / "light-angle-medium.npz"
    scene = builtin_scene("light-angle")
    shapes = steady_shapes(scene, state, n_elements=16, points=11)
    R = scene.rod.radius
    for name in ("3D", "rod"):
        h = np.array(shapes[name]["height"])
        assert np.allclose(h, h[::-1], atol=1e-3 * R), name
        assert R * 0.95 < h.min() < R * 1.1, name
    assert shapes["3D"]["chord"] == pytest.approx(7.6941e-3, rel=1e-4)
    assert shapes["3D"]["spin_rate"] == pytest.approx(-9.6999, rel=1e-3)

    # where each dissipates (validation.compare.dissipation_profile): mirror-symmetric
    # profiles (the element and node bookkeeping), and the 3D state, which spins as
    # fast, dissipates more than the rod model in all (measured 437 against 336 uW;
    # in every tenth but the middle fifth, where the rod is 27% more curved and
    # dissipates 7% more)
    from validation.compare import dissipation_profile

    prof = dissipation_profile(scene, state, n_elements=16)
    for name in ("3D", "rod"):
        pw = np.array(prof[name]["power"])
        assert np.all(pw > 0) and np.allclose(pw, pw[::-1], rtol=1e-3), name
    assert sum(prof["3D"]["power"]) > sum(prof["rod"]["power"])
    # the rod-like part (E D_00^2 + 4 mu (D_01^2 + D_02^2)) bounds the 3D density from
    # below at every point (E is lambda tr^2 + 2 mu D:D minimised over the lateral rates)
    rod_like, section = np.array(prof["3D"]["rod_like"]), np.array(prof["3D"]["section"])
    assert np.all(section > 0) and np.all(rod_like > section)


def test_the_3d_sections_swell_as_the_rod_models_section_swelling_says():
    """In the stored 3D rolling state the middle half's sections stand higher over
    their lowest points than the radius R, by the section's mean transverse
    eigenstretch: the arm is R (1 - nu_s <eps*>) with <eps*> the 3D field's own mean
    over those sections within 1% (measured -0.67%: the lowest point is on the side
    away from the light, which swells less than the mean), and with the rod model's
    disk mean for this light (rod_model.section_swelling) within 1.5% (measured -0.89%:
    the rod's mean, its depth through the rigid disk, is 5.2% larger than the 3D
    field's, whose depth is to the swollen surface: 0.24% of R more); the rigid disk R
    is 3.7% short. An independent check of the swelling law on the 3D model's own
    field. (With fem3d's earlier depth through the reference disk, the 5.72 s state:
    -0.29%, -0.24%, 4.4%.)"""
    from pathlib import Path

    import jax.numpy as jnp

    from fem3d import kernels as kn
    from fem3d.mesh import cylinder_mesh
    from rodmodel import rod
    from rodmodel.scene import effective_depth
    from rodmodel.stimulus import section_factors

    state = np.load(Path(__file__).parents[1] / "validation" / "states"
                    / "light-angle-medium.npz")
    scene = with_updates(builtin_scene("light-angle"), {"rod_model.section_swelling": True})
    L, R = float(state["rod_length"]), float(state["rod_radius"])
    mesh = cylinder_mesh(L, R, str(state["mesh"]))
    X = mesh.p.T
    x = X + state["u"][: X.size].reshape(-1, 3)
    s = (X[:, 0] - X[:, 0].min()) / L
    layers = np.unique(np.round(s * 1e6))
    arms = []
    for k in layers:
        on = np.round(s * 1e6) == k
        if 0.25 <= k * 1e-6 <= 0.75:
            arms.append(x[on, 2].mean() - x[on, 2].min())
    arm = np.mean(arms)
    # the rod model's swollen radius for the straight rod along x (frames d1, d2, d3 =
    # y, z, x), which this light crosses in the sections' plane
    p = rod.make_params(scene)
    t_full = scene.stimulus[0].schedule[-1][0]
    frame = jnp.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    mean, _, _ = rod.section_law(t_full, jnp.tile(frame, (p.n, 1, 1)), p)
    swollen = float(rod.contact_radius(mean, p)[p.n // 2])
    src = scene.stimulus[0]
    m1 = float(section_factors(effective_depth(src, scene.rod) / R)[0][0])  # m(z = d/R)
    assert swollen == pytest.approx(R * (1 - scene.rod.stimulus_poisson_ratio
                                         * src.amplitude * m1), rel=1e-9)
    # the 3D field's own mean over the same sections (reference volume weights)
    geo = kn.element_geometry(mesh)
    centres = (X[mesh.t.T].mean(axis=1)[:, 0] - X[:, 0].min()) / L
    mid = (centres > 0.25) & (centres < 0.75)
    w = np.asarray(geo.wdet)[mid]
    own = float((w * state["eps"][mid]).sum() / w.sum())
    assert arm == pytest.approx(R * (1 - scene.rod.stimulus_poisson_ratio * own), rel=1e-2)
    assert arm == pytest.approx(swollen, rel=1.5e-2)
    assert abs(arm / R - 1.0) > 0.03


def test_the_rod_put_into_a_rigidly_moved_3d_rod_has_its_motion_and_no_strain():
    """validation.compare.rod_state_of_3d on a 3D rod turned (2.5 rad), shifted and
    moving rigidly (translation and spin): the rod's nodes sit on the layers' moved
    centres with their velocities V + Omega x r, its frames are the turn applied to its
    start frame, its body spin is R^T Omega, and its strains and strain rates vanish,
    so it carries no stress: the closed form of a rigid motion."""
    import dataclasses
    import math

    import jax.numpy as jnp

    from fem3d.mesh import MeshResolution
    from fem3d.simulate import build_model
    from rodmodel import rod
    from rodmodel import rotations as rot
    from rodmodel.scene import Scene
    from validation.compare import rod_state_of_3d

    scene = with_updates(Scene(), {"rod.length": "4 mm", "rod.diameter": "1 mm",
                                   "ground.enabled": False, "ground.gravity": 0.0})
    scene = dataclasses.replace(scene, stimulus=())
    model, _ = build_model(scene, MeshResolution(8, 1, 6))
    a = np.array([0.3, -1.0, 0.5]) / np.linalg.norm([0.3, -1.0, 0.5])
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    Q = np.eye(3) + math.sin(2.5) * K + (1 - math.cos(2.5)) * K @ K
    b, V, Om = np.array([1e-3, -2e-3, 0.5e-3]), np.array([1e-3, 0, -2e-3]), np.array([2.0, -1.0, 3.0])
    X = model.mesh.p.T
    x = X @ Q.T + b
    state = model.initial_state(0.0, (x - X).ravel(), (V + np.cross(Om, x - b)).ravel())
    _, p, y = rod_state_of_3d(scene, model, state)
    N = p.n
    layers = X.reshape(model.n_layers, -1, 3).mean(axis=1) @ Q.T + b
    assert np.allclose(y[:, rod.X], layers, rtol=0, atol=1e-12)
    assert np.allclose(y[:, rod.V], V + np.cross(Om, layers - b), rtol=0, atol=1e-12)
    start = np.asarray(rot.to_matrix(jnp.asarray(rod.to_si(rod.initial_state(
        with_updates(scene, {"rod_model.n_elements": N}), p), p)[:1, rod.Q])))[0]
    frames = np.asarray(rot.to_matrix(jnp.asarray(y[:N, rod.Q])))
    assert np.allclose(frames, Q @ start, rtol=0, atol=1e-12)
    assert np.allclose(y[:N, rod.W], (Q @ start).T @ Om, rtol=0, atol=1e-10)
    _, (sig, kap), (dsig, dkap) = rod.strain_rates(jnp.asarray(y), p)
    for strain in (sig, kap, dsig, dkap):
        assert np.abs(np.asarray(strain)).max() < 1e-10


def test_the_rod_models_finite_section_law_in_the_3d_rolling_state():
    """validation.compare.same_state on the stored medium state (its own modes): the
    rod model with the finite section law, put into the 3D rod's kinematics (58
    elements, one per layer), is driven as hard as the 3D rod (drive within 5%;
    measured +0.8% on the 6.72 s surface-depth state, -3.0% on the 5.72 s
    reference-disk one) and its viscous bending moments equal the uniaxial part
    beta E D_00 of the 3D Kelvin-Voigt stress (rms within 6%; measured -1.2%, before
    -3.5%): at the same fibre rates both models' fibre law is the same. (The 3D rod's
    full viscous moment is 1.21x that part, before 1.24x: the section's lateral rates,
    README Known discrepancies.)"""
    from pathlib import Path

    from validation.compare import same_state

    state = Path(__file__).parents[1] / "validation" / "states" / "light-angle-medium.npz"
    scene = with_updates(builtin_scene("light-angle"), {"rod_model.section_law": "finite"})
    d = same_state(scene, state)
    assert d["exact"] and d["n_elements"] == 58
    assert d["spin_rate"]["rod"] == pytest.approx(d["spin_rate"]["3D"], rel=2e-3)
    assert d["power"]["rod"]["stimulus"] == pytest.approx(d["power"]["3D"]["stimulus"], rel=5e-2)
    assert d["rms"]["rod viscous"] == pytest.approx(d["rms"]["3D viscous uniaxial"], rel=6e-2)


def test_the_report_says_where_the_3d_rod_runs_away():
    """A stored unstable point (90 deg: the 3D rod self-starts from rest) gives the
    report no velocity to compare but a verdict on whether the rod model runs away too."""
    from validation.report import markdown

    ref = reference_for(with_updates(builtin_scene("light-angle"), {"light.angle": "90 deg"}))
    assert ref is not None and ref.unstable
    row = {"light.angle": 90.0, "unit": "deg", "rod_steady_velocity": 0.3,
           "rod_refined_steady_velocity": 0.3, "rod_numerical_error": 0.0,
           "fem3d_steady_velocity": ref.velocity, "rod_vs_fem3d": math.nan,
           "fem3d_source": ref.label(), "fem3d_unstable": True, "rod_status": "completed"}
    case = {"figure": "fig11", "scene": "light-angle", "key": "light.angle", "paper": "p",
            "targeted": True, "fem3d_mesh": None, "rows": [row]}
    text = markdown([case], quick=False)
    assert "| runs away |" in text and "3D unstable (runs away); the rod too: agree" in text
    text = markdown([dict(case, rows=[dict(row, rod_status="steady-state")])], quick=False)
    assert "rod steady: the models disagree" in text


def test_the_report_compares_the_rod_model_along_a_3d_track(tmp_path):
    """A stored point with its track (the 19 mm rod: it curls and folds before it
    settles) has the rod model compared along it. Stored as drifting (no steady speed)
    the report gives no velocity, only the track; settled, both. The verdict says how
    far apart the two are and over what time, and a plot shows both tracks."""
    import dataclasses

    from validation.compare import track_difference
    from validation.report import markdown, plot_case

    ref = reference_for(with_updates(builtin_scene("light-angle"), {"rod.length": "19 mm"}))
    assert ref is not None and ref.track is not None and ref.has_velocity
    drift = dataclasses.replace(ref, drifting=True, settled=False, steady_velocity=math.nan)
    assert "drifting" in drift.label() and not drift.has_velocity
    assert math.isnan(drift.velocity)
    row = {"rod.length": 19.0, "unit": "mm", "rod_steady_velocity": 6.6e-4,
           "rod_refined_steady_velocity": 6.6e-4, "rod_numerical_error": 0.0,
           "fem3d_steady_velocity": drift.velocity, "rod_vs_fem3d": math.nan,
           "fem3d_source": drift.label(), "fem3d_unstable": False, "fem3d_drifting": True,
           "track_until": 2.0, "track_distance": 0.04, "track_curl": 0.05,
           "track_speed": 7.2e-3, "track_reference_speed": 7.1e-3, "track_half_time": 1.5,
           "track_reference_half_time": 1.4, "rod_status": "steady-state"}
    case = {"figure": "fig13", "scene": "light-angle", "key": "rod.length", "paper": "p",
            "targeted": True, "fem3d_mesh": None, "rows": [row]}
    text = markdown([case], quick=False)
    assert "| drifts |" in text
    assert ("3D drifts (no steady speed); along the 3D track to 2 s the rod model's "
            "distance is within 4.00% and its curl within 5.00%, its chord half-way at "
            "1.5 s against 1.4 s, speed over the last 0.5 s 7.2 against 7.1 mm/s") in text
    assert "fig13_tracks.png" in text
    settled = dict(row, fem3d_drifting=False, fem3d_steady_velocity=ref.velocity,
                   rod_vs_fem3d=6.6e-4 / ref.velocity - 1, fem3d_source=ref.label())
    text = markdown([dict(case, rows=[settled])], quick=False)
    assert "| drifts |" not in text
    assert ("OUTSIDE target (3D not mesh-converged); along the 3D track to 2 s the rod "
            "model's distance is within 4.00%") in text
    # the track against itself: no difference, and the tracks' plot is written
    tr = ref.track
    line = np.linspace(-9.5e-3, 9.5e-3, 21)
    x = np.zeros((len(tr["time"]), 21, 3))
    x[:, :, 0] = line * (tr["chord"][:, None] / 19e-3)
    x[:, :, 1] = tr["distance"][:, None]
    d = track_difference(tr["time"], x, ref.scene, tr)
    assert d["distance"] < 1e-12 and d["curl"] < 1e-12
    assert d["speed"] == pytest.approx(d["reference_speed"], rel=1e-12)
    assert d["half_time"] == pytest.approx(d["reference_half_time"], rel=1e-12)
    plot_case(dict(case, rows=[dict(row, track_series=d["series"])]), tmp_path)
    assert (tmp_path / "fig13_tracks.png").stat().st_size > 10_000


def test_heading_is_the_turn_of_the_chord_seen_from_above():
    """A straight rod turned about the ground normal by known angles (either way, past
    90 deg): `heading_changes` gives them back, in both the track and the measures."""
    from rodmodel.measures import heading_changes, rolling_measures, shape_track
    from rodmodel.scene import builtin_scene

    scene = builtin_scene("steering")
    angles = np.radians([0.0, 10.0, -35.0, 120.0, -170.0])
    s = np.linspace(-6.5e-3, 6.5e-3, 11)
    x = np.zeros((len(angles), len(s), 3))
    x[:, :, 0] = np.cos(angles)[:, None] * s + 1e-3
    x[:, :, 1] = np.sin(angles)[:, None] * s
    x[:, :, 2] = scene.rod.radius
    np.testing.assert_allclose(heading_changes(x, scene), angles, atol=1e-12)
    t = np.arange(len(angles), dtype=float)
    np.testing.assert_allclose(shape_track(t, x, scene, t)["heading"], angles, atol=1e-12)
    assert rolling_measures(t, x, scene)["heading_change"] == pytest.approx(angles[-1])


def test_track_half_time_is_when_the_chord_passes_half_way():
    """validation.compare.track_difference's half-times on a chord falling linearly from
    19 to 1 mm over 2 s (half-way, 10 mm, at 1 s) and the same fall 0.2 s later (1.2 s),
    both sampled every 0.1 s: linear interpolation gives them exactly."""
    from validation.compare import track_difference

    scene = with_updates(builtin_scene("light-angle"), {"rod.length": "19 mm"})
    t = np.linspace(0.0, 2.0, 21)
    chord = 19e-3 - 9e-3 * t
    track = {"time": t, "distance": 1e-3 * t, "chord": chord}
    late = np.clip(19e-3 - 9e-3 * (t - 0.2), None, 19e-3)
    line = np.linspace(-0.5, 0.5, 11)
    x = np.zeros((len(t), 11, 3))
    x[:, :, 0] = line * late[:, None]
    x[:, :, 1] = 1e-3 * t[:, None]
    d = track_difference(t, x, scene, track)
    assert d["reference_half_time"] == pytest.approx(1.0, abs=1e-12)
    assert d["half_time"] == pytest.approx(1.2, abs=1e-12)
    assert d["distance"] < 1e-12


def test_every_stored_gap_covers_stored_3d_points():
    """Each [[gap]] (what the rod model misses where it is outside the target) is about
    physics a stored 3D point was run for, and the points inside the target have none."""
    gaps = load_gaps()
    assert gaps and all(g.misses and g.would_take and g.see for g in gaps)
    for g in gaps:
        for s in g.scenes:
            assert reference_for(s) is not None
    base = builtin_scene("light-angle")
    assert gap_for(base) == gaps[0]
    assert gap_for(with_updates(base, {"light.angle": "45 deg", "rod_model.n_elements": 8}))
    assert gap_for(with_updates(base, {"rod.diameter": "0.76 mm"})) is None  # -3.6%: inside


@pytest.mark.parametrize("text, field", [
    ('scene = "light-angle"\nsets = [{}]\nmisses = "m"\nwould_take = "w"', "missing .'see'"),
    ('scene = "light-angle"\nsets = {}\nmisses = "m"\nwould_take = "w"\nsee = "s"', "gap 1.sets"),
    ('scene = "light-angle"\nsets = [{}]\nmisses = " "\nwould_take = "w"\nsee = "s"',
     "gap 1.misses"),
    ('scene = "light-angle"\nsets = [{}]\nmisses = "m"\nwould_take = "w"\nsee = "s"\nx = 1',
     "unknown key"),
    ('scene = "light-angle"\nsets = [{ "rod.colour" = 1 }]\nmisses = "m"\nwould_take = "w"\n'
     'see = "s"', "rod.colour"),
])
def test_a_bad_gap_is_refused_by_field(tmp_path, text, field):
    _refused_by_field(tmp_path, "gap", text, field, load_gaps)


def test_the_report_names_what_the_rod_model_misses_outside_the_target():
    """A targeted point outside the 5% target gets its stored gap under the table (what
    the rod model misses and what it would take); one without a stored gap is said to be
    not analysed; one inside the target, and every point of a quick report, get none."""
    from validation.report import markdown

    gap = gap_for(builtin_scene("light-angle"))

    def row(angle, d, with_gap):
        return {"light.angle": angle, "unit": "deg", "rod_steady_velocity": 1e-3,
                "rod_refined_steady_velocity": 1e-3, "rod_numerical_error": 0.0,
                "fem3d_steady_velocity": 1e-3 / (1 + d), "rod_vs_fem3d": d,
                "fem3d_source": "fine (22080 hex), settled, mesh-converged",
                "fem3d_unstable": False, "rod_status": "steady-state",
                "rod_model_misses": gap.misses if with_gap else "",
                "rod_model_would_take": gap.would_take if with_gap else "",
                "rod_model_gap_see": gap.see if with_gap else ""}

    case = {"figure": "fig11", "scene": "light-angle", "key": "light.angle", "paper": "p",
            "targeted": True, "fem3d_mesh": None,
            "rows": [row(60.0, -0.28, True), row(30.0, -0.34, False), row(75.0, 0.02, True)]}
    text = markdown([case], quick=False)
    assert f"- **light.angle = 60 deg** (-28.00%): *Misses:* {gap.misses}" in text
    assert f"*What it would take:* {gap.would_take} (See {gap.see}.)" in text
    assert "- **light.angle = 30 deg** (-34.00%): not analysed yet" in text
    assert "light.angle = 75 deg**" not in text
    assert "what it misses" not in markdown([case], quick=True)


def test_the_report_sets_the_rod_models_spin_beside_the_3d_runs(tmp_path):
    """A point's stored spin is read in rad/s from any unit of angular velocity, and the
    report prints the rod model's spin and rolling per turn beside the 3D run's with
    their relative differences, or a dash where the point stores no spin, and the rod
    model's feet turn."""
    from validation.report import markdown

    path = tmp_path / "ref.toml"
    path.write_text('[[point]]\nscene = "light-angle"\nset = {}\nmesh = "coarse"\n'
                    'hex = 1\nsteady_velocity = "1 mm/s"\nspin_rate = "-60 rpm"\n'
                    'settled = true\nmesh_converged = false\ndate = "d"\ncommand = "c"\n')
    (p,) = load_points(path)
    assert p.spin_rate == pytest.approx(-2 * math.pi, rel=1e-12)

    def row(angle, spin3):
        return {"light.angle": angle, "unit": "deg", "rod_steady_velocity": 1e-3,
                "rod_refined_steady_velocity": 1e-3, "rod_numerical_error": 0.0,
                "fem3d_steady_velocity": 1e-3, "rod_vs_fem3d": 0.0,
                "fem3d_source": "medium", "fem3d_unstable": False, "rod_status": "steady-state",
                "rod_spin_rate": -4.654, "fem3d_spin_rate": spin3,
                "rod_vs_fem3d_spin": (4.654 - abs(spin3)) / abs(spin3),
                "rod_rolling_per_turn": 72.3e-6, "fem3d_rolling_per_turn": 0.3841e-3 / abs(spin3),
                "rod_vs_fem3d_rolling_per_turn": 72.3e-6 * abs(spin3) / 0.3841e-3 - 1,
                "rod_feet_turn_deg": 76.08}

    case = {"figure": "fig11", "scene": "light-angle", "key": "light.angle", "paper": "p",
            "targeted": True, "fem3d_mesh": None,
            "rows": [row(30.0, -4.770), row(45.0, math.nan)]}
    lines = [ln for ln in markdown([case], quick=False).splitlines() if ln.startswith("| ")]
    assert "spin rod / 3D (rad/s) | per turn rod / 3D (µm/rad) | rod feet turn (deg)" in lines[0]
    # the 3D rod's 0.3841 mm/s at 4.770 rad/s: 80.52 µm per radian
    assert "| -4.654 / -4.77 (-2.43%) | 72.3 / 80.52 (-10.21%) | 76.1 |" in lines[1]
    assert len(lines[1].split("|")) == len(lines[0].split("|"))
    assert "| +0.00% | — | — | 76.1 | — |" in lines[2]
    assert len(lines[2].split("|")) == len(lines[0].split("|"))
