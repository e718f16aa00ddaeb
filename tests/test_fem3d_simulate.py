"""fem3d runs: run directory, ParaView fields, checkpoints and resume, the CLI."""
import json
from types import SimpleNamespace

import numpy as np
import pytest

from rodmodel.scene import Scene, SceneError, builtin_scene, with_updates

SETS = {"rod.length": "4 mm", "rod.diameter": "2 mm", "rod.density": 1000.0,
        "rod.youngs_modulus": "10 MPa", "rod.poisson_ratio": 0.3, "damping.time": 1e-3,
        "ground.incline": 0.3, "ground.friction": 0.5, "run.output_interval": 0.001,
        "run.stop_when_steady": False, "fem3d.mesh": "coarse"}


def _scene(duration):
    return with_updates(Scene(name="incline"), {**SETS, "run.duration": duration})


def test_run_directory_fields_and_resume(tmp_path):
    import meshio

    from fem3d.simulate import simulate

    full = simulate(_scene(0.004), out=tmp_path / "full")
    assert full.status == "completed" and len(full.t) == 5
    for f in ("summary.json", "scene.toml", "trajectory.npz", "cm_path.png", "snapshots.png",
              "fields.pvd", "checkpoint.npz"):
        assert (tmp_path / "full" / f).stat().st_size > 0
    summary = json.loads((tmp_path / "full" / "summary.json").read_text())
    assert summary["model"] == "fem3d"
    for key in ("mean_velocity", "steady_velocity", "heading_change", "spin_rate",
                "radius_of_curvature", "n_elements"):
        assert key in summary
    vtu = meshio.read(tmp_path / "full" / "fields" / "step_00004.vtu")
    assert {"displacement", "contact_pressure"} <= set(vtu.point_data)
    assert {"eigenstrain", "von_mises"} <= set(vtu.cell_data)
    assert vtu.point_data["contact_pressure"].max() > 0
    # half a run, then resume to the full duration: the same trajectory
    simulate(_scene(0.002), out=tmp_path / "part")
    res = simulate(_scene(0.004), out=tmp_path / "part", resume=True)
    assert len(res.t) == 5
    assert np.allclose(res.x, full.x, rtol=0, atol=1e-9 * 1e-3)
    pvd = (tmp_path / "part" / "fields.pvd").read_text()
    assert pvd.count("<DataSet") == 5
    # a resumed run is the same run: other physics is refused, naming the field
    with pytest.raises(SceneError, match="ground.friction"):
        simulate(with_updates(_scene(0.006), {"ground.friction": 0.4}), out=tmp_path / "part",
                 resume=True)


def test_cli_refuses_with_the_field_name(capsys, tmp_path):
    from fem3d.cli import run

    args = SimpleNamespace(scene="light-angle", set=None, out=str(tmp_path / "x"), quiet=True,
                           mesh="huge", resume=False)
    assert run(args) == 2
    assert "fem3d.mesh" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    from fem3d.simulate import check_supported
    with pytest.raises(SceneError, match="stimulus.amplitude"):
        sc = with_updates(Scene(), {})
        from rodmodel.scene import scene_from_dict, scene_to_dict
        d = scene_to_dict(sc, units=False)
        d["stimulus"] = [{"kind": "light", "amplitude": -0.6}, {"kind": "heat", "amplitude": -0.6}]
        check_supported(scene_from_dict(d))


def test_a_mesh_too_short_for_the_rods_curl_is_refused_or_warned():
    """The layers must follow the free curl of the lit rod (0.31 /mm at most for the
    paper's light): 14 layers along 145 mm (L/D = 250) are 3.2 rad each, refused before
    any compute with the layers it needs; along 58 mm, 1.3 rad each, a warning; along
    13 mm, 0.28 rad, nothing."""
    import warnings

    from fem3d.simulate import check_supported

    base = with_updates(builtin_scene("light-angle"), {"fem3d.mesh": "16x1x14"})
    with pytest.raises(SceneError, match=r"fem3d.mesh: .* 3.17 rad per layer.*16x1x89"):
        check_supported(with_updates(base, {"rod.length": "145 mm"}))
    with pytest.warns(UserWarning, match="fem3d.mesh: .*16x1x36"):
        check_supported(with_updates(base, {"rod.length": "58 mm"}))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_supported(base)


def test_cli_runs_a_short_scene(capsys, tmp_path):
    from fem3d.cli import run

    sets = [f"{k}={json.dumps(v) if not isinstance(v, str) else repr(v)}" for k, v in SETS.items()]
    args = SimpleNamespace(scene="light-angle", set=sets + ["run.duration=0.002"],
                           out=str(tmp_path / "r"), quiet=True, mesh=None, resume=False)
    assert run(args) == 0
    out = capsys.readouterr().out
    assert "mean velocity" in out and "3D mesh" in out
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["status"] == "completed"


@pytest.mark.parametrize("name", sorted(__import__("rodmodel.scene", fromlist=["catalogue"])
                                        .catalogue()))
def test_every_catalogue_scene_starts_in_3d(name):
    """Each scene of the paper's catalogue, as shipped (stimulus schedules,
    masks, pushes, inclines, response times), is accepted by the 3D model and
    steps through its first 6 ms with finite, energy-bounded states (a small mesh
    shared by all, so the kernels compile once; the full runs are reference
    runs: ``stimroll fem NAME``)."""
    from fem3d.mesh import MeshResolution
    from fem3d.simulate import simulate
    from rodmodel.scene import load_scene

    scene = with_updates(load_scene(name), {"run.duration": 0.006, "run.output_interval": 0.002,
                                            "run.stop_when_steady": False,
                                            "fem3d.write_fields": False})
    res = simulate(scene, mesh=MeshResolution(8, 1, 8))
    assert res.status == "completed" and len(res.t) == 4
    assert np.all(np.isfinite(res.x)) and res.steps >= 3


def test_start_from_a_run_on_another_mesh(tmp_path):
    """Mesh sequencing (simulate(start_from=...)): a run on a finer mesh continues
    a coarser run's rolling where it stopped: same time, same centreline and spin
    (the transfer is exact for the rigid part of the motion), then runs on."""
    from fem3d.mesh import MeshResolution
    from fem3d.simulate import simulate

    src = simulate(_scene(0.006), mesh=MeshResolution(8, 1, 4), out=tmp_path / "coarse")
    assert src.spin_rate[-1] != 0.0
    scene = with_updates(_scene(0.01), {"fem3d.write_fields": False})
    res = simulate(scene, mesh=MeshResolution(16, 1, 4), out=tmp_path / "fine",
                   start_from=tmp_path / "coarse")
    assert res.status == "completed"
    assert res.t[0] == pytest.approx(0.006) and len(res.t) == 5
    R = 1e-3
    # measured: 7e-9 R and 1e-7 (the motion is nearly rigid over the section)
    assert np.abs(res.x[0] - src.x[-1]).max() < 1e-6 * R
    assert res.spin_rate[0] == pytest.approx(src.spin_rate[-1], rel=1e-5)
    assert res.spin_rate[-1] > 1.2 * res.spin_rate[0]  # and it rolls on, downhill
    summary = json.loads((tmp_path / "fine" / "summary.json").read_text())
    assert summary["started_from"]["t"] == pytest.approx(0.006)
    assert summary["started_from"]["mesh"] == "8x1x4"
    # the exported start state (what a repository can keep) starts the same run
    from fem3d.simulate import export_state
    state = export_state(tmp_path / "coarse", tmp_path / "state.npz")
    assert state.stat().st_size < 0.2 * (tmp_path / "coarse" / "checkpoint.npz").stat().st_size
    again = simulate(with_updates(scene, {"run.duration": 0.008}), mesh=MeshResolution(16, 1, 4),
                     start_from=state)
    assert np.allclose(again.x, res.x[:3], rtol=0, atol=1e-12)
    with pytest.raises(SceneError, match="start_from"):
        simulate(scene, mesh=MeshResolution(16, 1, 4), start_from=tmp_path / "nothing")
    with pytest.raises(SceneError, match="run.duration"):
        simulate(_scene(0.004), mesh=MeshResolution(16, 1, 4), start_from=tmp_path / "coarse")


def test_stored_medium_state_is_the_curled_rolling_rod():
    """validation/states/light-angle-medium.npz (the medium-mesh light-angle run at
    6.72 s, with the depth to the sections' surface, README "fem3d") loads and carries
    onto another mesh as the curled, rolling rod it was: spin -9.6999 rad/s and chord
    7.6941 mm in its own record; on its own mesh it is the run's state itself (its
    incompatible modes included): its power budget closes, drive = viscous + ground,
    to 2% of the drive (measured 1.8%: the polygon bumps as it rolls, so the energy is
    not quite steady; the speed's 0.1 s windows vary by 0.7%)."""
    from pathlib import Path

    from fem3d.mesh import MeshResolution
    from fem3d.simulate import build_model, stored_state, transfer_state
    from rodmodel.scene import load_scene

    path = Path(__file__).parents[1] / "validation" / "states" / "light-angle-medium.npz"
    scene = load_scene("light-angle")
    model, _ = build_model(scene, MeshResolution(8, 1, 8))
    state, info = transfer_state(path, scene, model)
    assert info["mesh"] == "24x3x58" and state.t == pytest.approx(6.72)
    assert model.spin(state.u, state.v) == pytest.approx(-9.700, abs=0.02)
    c = model.centreline(state.u)
    assert np.linalg.norm(c[-1] - c[0]) == pytest.approx(7.694e-3, rel=2e-3)
    assert not stored_state(path, scene, model)[1]  # another mesh: carried over
    own, _ = build_model(scene, info["mesh"])
    exact_state, exact = stored_state(path, scene, own)
    pw = own.power_budget(exact_state)
    assert exact and pw["stimulus"] - pw["viscous"] + pw["contact"] == pytest.approx(
        0.0, abs=2e-2 * pw["stimulus"])
    # the state says the 3D law it is in balance with, and is not rebuilt under another
    with np.load(path) as f:
        assert json.loads(str(f["law"])) == {"viscous_bbar": False, "surface_depth": True}
    disk = with_updates(scene, {"fem3d.surface_depth": False})
    with pytest.raises(SceneError, match="fem3d.surface_depth"):
        stored_state(path, disk, own)
    assert not stored_state(path, disk, model)[1]  # carried onto another mesh: a start
