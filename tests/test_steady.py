"""Steady rolling as a relative equilibrium (rodmodel.steady), held against the time
integration of the same model: the solved state against a run's steady state, the
predicted growth rate against a perturbed run, and the steady map that continues it.
"""

import math

import numpy as np
import pytest

from rodmodel.scene import SceneError, builtin_scene, scene_from_dict, scene_to_dict
from rodmodel.simulation import simulate
from rodmodel.steady import solve_steady


@pytest.mark.slow  # ~2 min (a 5 s run and the solve with its stability, two compiles)
def test_steady_climb_is_the_runs_steady_state():
    """Climbing the 5 deg incline: continuation from rest (stimulus, then tilt) lands on
    the state a run reaches. The run stops once two 0.5 s windows agree to 1%; its
    transient then decays at >= 9.5/s (the solve's slowest excitable mode), so the run's
    figures are converged well inside 0.1%. Measured: 1.26874 against 1.26883 mm/s."""
    scene = builtin_scene("phototropic-incline")
    run = simulate(scene, budget=False)
    sol = solve_steady(scene)
    assert run.status == "steady"
    # the axial drift (odd under the mirror, 6.8/s) is what a 5 s run only just seeds
    assert sol.status == "drifting" and 5.0 < sol.odd_growth_rate < 9.0
    assert sol.growth_rate < 0
    m = run.measures
    assert sol.measures["steady_velocity"] == pytest.approx(m["steady_velocity"], rel=1e-3)
    assert sol.measures["spin_rate"] == pytest.approx(m["spin_rate"], rel=1e-3)
    assert sol.measures["radius_of_curvature"] == pytest.approx(m["radius_of_curvature"],
                                                                rel=1e-3)
    # uphill (+y on the incline), as the run
    assert sol.measures["steady_velocity_vector"][1] > 0 and m["steady_velocity_vector"][1] > 0


def _light_from_above():
    d = scene_to_dict(builtin_scene("light-angle"), units=False)
    d["stimulus"][0]["elevation"] = math.pi / 2
    # on from the start, so the state is steady (two points: the catalogue's layout,
    # which shares the compiled solver with the incline test)
    d["stimulus"][0]["schedule"] = [[0.0, 1.0], [0.05, 1.0]]
    d["run"].update(duration=0.15, output_interval=0.005, stop_when_steady=False)
    return scene_from_dict(d)


def test_unstable_state_grows_at_the_predicted_rate():
    """Light from straight above: the symmetric arch is a relative equilibrium at rest,
    unstable (the strict xfail in test_catalogue). The largest eigenvalue of the
    co-moving linearisation (61.79/s) is the rate at which a run started from that state
    with a 0.1 um/s sideways nudge grows (fit over 0.05-0.15 s: 61.76/s)."""
    scene = _light_from_above()
    sol = solve_steady(scene)
    assert sol.status == "unstable"
    assert sol.measures["steady_velocity"] < 1e-12
    y = sol.state.copy()
    y[:, 4] += 1e-7  # m/s along the ground's e_y, the rolling direction
    run = simulate(scene, initial=y, budget=False)
    vy = run.v[:, :, 1].mean(axis=1)
    late = run.t >= 0.05
    measured = np.polyfit(run.t[late], np.log(np.abs(vy[late])), 1)[0]
    assert 1e-4 < abs(vy[-1]) < 1e-2  # grew, and stayed linear-ish
    assert measured == pytest.approx(sol.growth_rate, rel=0.01)


def test_steady_map_continues_the_solution(tmp_path):
    """A 3-point steady map (the default method): every point solved by continuation
    from its neighbour equals the same point solved from rest (to 1e-6), is stable, and
    the velocity rises with the light's elevation (Fig. 11)."""
    import xarray as xr

    from rodmodel.cli import main
    from rodmodel.scene import with_updates

    assert main(["map", "light-angle", "--vary", "light.angle=50:60:3", "--out",
                 str(tmp_path), "--quiet"]) == 0
    ds = xr.open_dataset(tmp_path / "map.nc")
    assert list(ds["method"].values) == ["steady"] * 3
    assert list(ds["status"].values) == ["steady-state"] * 3
    v = ds["steady_velocity"].values
    assert np.all(np.diff(v) > 0)
    assert np.all(np.isnan(ds["mean_velocity"].values))  # transient: not solved for
    alone = solve_steady(with_updates(builtin_scene("light-angle"), {"light.angle": "55 deg"}))
    assert v[1] == pytest.approx(alone.measures["steady_velocity"], rel=1e-6)


def test_bad_input_is_refused():
    from rodmodel.scene import with_updates

    scene = builtin_scene("light-angle")
    with pytest.raises(SceneError, match="ground.enabled"):
        solve_steady(with_updates(scene, {"ground.enabled": False}))
    with pytest.raises(SceneError, match="initial state of shape"):
        simulate(scene, initial=np.zeros((5, 13)))
    with pytest.raises(SceneError, match="guess must be"):
        solve_steady(scene, guess=np.zeros(3))


def test_window_speeds_resolve_a_change_within_the_steady_windows():
    """rodmodel.measures.window_speeds (the fem3d convergence table's settled?
    column): a CM path at 1 mm/s that speeds up to 2 mm/s at 1.5 s reads exactly
    1 / 1 / 2 / 2 mm/s over the last four half-windows (0.25 s each)."""
    from rodmodel.measures import window_speeds
    from rodmodel.scene import load_scene

    t = np.linspace(0.0, 2.0, 201)
    y = np.where(t < 1.5, 1e-3 * t, 1.5e-3 + 2e-3 * (t - 1.5))
    x = np.zeros((t.size, 3, 3))
    x[:, :, 1] = y[:, None]
    x[:, :, 0] = np.array([-1e-3, 0.0, 1e-3])
    got = window_speeds(t, x, load_scene("light-angle"))
    assert np.allclose(got, [1e-3, 1e-3, 2e-3, 2e-3], rtol=1e-9)



def test_progress_note_reads_the_last_windows():
    """rodmodel.measures.progress_note (both models' progress bars): the same path
    reads 2 mm/s over the last half-window and the steady test's change between the
    last two 0.5 s windows (1 then 2 mm/s), (2 - 1) / 2 = 50%, the same as
    steady_change; before two windows, the speed alone."""
    from rodmodel.measures import progress_note, steady_change
    from rodmodel.scene import load_scene

    scene = load_scene("light-angle")
    t = np.linspace(0.0, 2.0, 201)
    y = np.where(t < 1.5, 1e-3 * t, 1.5e-3 + 2e-3 * (t - 1.5))
    x = np.zeros((t.size, 3, 3))
    x[:, :, 1] = y[:, None]
    x[:, :, 0] = np.array([-1e-3, 0.0, 1e-3])
    assert steady_change(t, x, scene) == pytest.approx(0.5, rel=1e-9)
    assert progress_note(t, x, scene) == "v 2 mm/s, change 50% (steady < 1%)"
    assert progress_note(list(t), list(x), scene) == progress_note(t, x, scene)  # 3D's lists
    assert progress_note(t[:60], x[:60], scene) == "v 1 mm/s"
    assert progress_note(t[:1], x[:1], scene) == ""

def test_local_curvature_of_a_helix_is_its_closed_form():
    """rodmodel.measures.local_curvature (validation.compare.steady_shapes) on a
    helix of radius a and pitch 2 pi b: kappa = a / (a^2 + b^2) everywhere, to the
    discretisation's O(h^2); and the mean over a circle arc gives its radius."""
    from rodmodel.measures import curvature_radius_3d, local_curvature

    a, b = 2e-3, 0.5e-3
    for n, tol in ((200, 2e-4), (400, 5e-5)):
        th = np.linspace(0.0, 4.0, n)
        pts = np.stack([a * np.cos(th), a * np.sin(th), b * th], axis=1)
        assert np.allclose(local_curvature(pts), a / (a**2 + b**2), rtol=tol)
    arc = np.linspace(0.0, 3.0, 300)
    circle = 3e-3 * np.stack([np.cos(arc), np.sin(arc), 0 * arc], axis=1)
    assert curvature_radius_3d(circle) == pytest.approx(3e-3, rel=1e-4)


def test_lift_is_the_highest_point_above_a_lying_rods_axis():
    """rodmodel.measures.lift: 0 for a rod lying on the ground (axis one radius up),
    h for one whose end is raised by h; on an incline, measured along its normal."""
    from rodmodel.measures import lift
    from rodmodel.scene import builtin_scene, ground_frame, with_updates

    scene = builtin_scene("light-angle")
    r = scene.rod.radius
    s = np.linspace(-6e-3, 6e-3, 21)
    lying = np.stack([s, 0 * s, r + 0 * s], axis=1)
    assert lift(lying, scene) == pytest.approx(0.0, abs=1e-15)
    raised = lying.copy()
    raised[-1, 2] += 0.4e-3
    assert lift(raised, scene) == pytest.approx(0.4e-3, rel=1e-12)
    tilted = with_updates(scene, {"ground.incline": "20 deg"})
    _, _, n = (np.array(v) for v in ground_frame(tilted.ground))
    on_slope = np.stack([s, 0 * s, 0 * s], axis=1) + (r + np.where(s > 5e-3, 1e-3, 0.0))[:, None] * n
    assert lift(on_slope, tilted) == pytest.approx(1e-3, rel=1e-12)
