"""The command line as a user would call it."""

import json

import pytest

from rodmodel.cli import main


def test_scenes_and_show(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    assert "phototropic-flat" in out and "backward-rolling" in out
    assert main(["show", "steering", "--set", "rod.length=20e-3"]) == 0
    out = capsys.readouterr().out
    assert 'length = "20 mm"' in out and "mask" in out


def test_bad_input_is_refused_before_compute(capsys, tmp_path):
    assert main(["run", "light-angle", "--set", "rod.diameter='-1 mm'",
                 "--out", str(tmp_path / "x"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "rod.diameter: must be greater than 0" in err
    assert not (tmp_path / "x").exists()
    assert main(["run", "no-such-scene", "--quiet"]) == 2
    assert "no built-in scene 'no-such-scene'" in capsys.readouterr().err


def test_run_writes_summary_trajectory_and_plots(capsys, tmp_path):
    out = tmp_path / "run"
    code = main(["run", "light-angle", "--set", "rod_model.n_elements=16",
                 "--set", "run.duration='0.1 s'", "--set", "run.stop_when_steady=false",
                 "--out", str(out), "--quiet"])
    assert code == 0
    text = capsys.readouterr().out
    assert "mean velocity" in text and "steady velocity" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["simulated_time"] == 0.1 or abs(summary["simulated_time"] - 0.1) < 1e-9
    for f in ("trajectory.npz", "cm_path.png", "snapshots.png", "power.png", "scene.toml"):
        assert (out / f).stat().st_size > 0
    assert summary["power_W"]["stimulus"] > 0 and summary["power_W"]["viscous"] > 0
    assert "power budget" in text


def test_map_rejects_bad_vary_before_compute(capsys):
    assert main(["map", "light-angle", "--vary", "rod.colour=1:2:3", "--quiet"]) == 2
    assert "no scene field 'colour'" in capsys.readouterr().err
    assert main(["map", "light-angle", "--vary", "light.angle=0:90:0", "--quiet"]) == 2
    assert "is empty" in capsys.readouterr().err
    assert main(["map", "light-angle", "--vary", "rod.diameter=-1,1", "--quiet"]) == 2
    assert "rod.diameter: must be greater than 0" in capsys.readouterr().err
    assert main(["map", "light-angle", "--vary", "light.angle=40,60", "--batch-size", "0",
                 "--quiet"]) == 2
    assert "--batch-size must be at least 1" in capsys.readouterr().err


def test_map_tiny(tmp_path, capsys):
    """A 2-point simulated map equals the single runs of its points (batching changes
    nothing; a map's steps are free, not landed on the outputs, so the single run is
    stepped the same way)."""
    import xarray as xr

    from rodmodel.scene import builtin_scene, with_updates
    from rodmodel.simulation import simulate_batch

    sets = ["rod_model.n_elements=16", "run.duration='0.1 s'", "run.stop_when_steady=false"]
    # both scenes in one jax.vmap batch: each member as if run alone
    args = ["map", "light-angle", "--vary", "light.angle=40,60", "--out", str(tmp_path),
            "--quiet", "--method", "simulate", "--batch-size", "2"]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 0
    ds = xr.open_dataset(tmp_path / "map.nc")
    assert (tmp_path / "map.csv").exists() and (tmp_path / "map.png").exists()
    single = simulate_batch([with_updates(builtin_scene("light-angle"), {
        "rod_model.n_elements": 16, "run.duration": "0.1 s", "run.stop_when_steady": False,
        "light.angle": "40 deg"})], budget_at_steps=False)[0]
    v = float(ds["steady_velocity"].sel({"light.angle": 40.0}))
    assert abs(v - single.measures["steady_velocity"]) <= 1e-6 * abs(v)


def test_validate_rejects_bad_input_before_compute(capsys, tmp_path):
    assert main(["validate", "fig99", "--out", str(tmp_path / "v"), "--quiet"]) == 2
    assert "unknown figure" in capsys.readouterr().err
    assert main(["validate", "fig11", "--fem-mesh", "huge", "--out", str(tmp_path / "v"),
                 "--quiet"]) == 2
    assert "unknown preset 'huge'" in capsys.readouterr().err
    assert main(["validate", "fig11", "--section-mesh", "24", "--out", str(tmp_path / "v"),
                 "--quiet"]) == 2
    assert "--section-mesh: section mesh '24'" in capsys.readouterr().err
    assert not (tmp_path / "v").exists()


def test_steady_section_viscosity_refuses_a_bad_slice_before_compute(capsys, tmp_path):
    out = tmp_path / "s"
    assert main(["steady", "light-angle", "--section-viscosity", "24", "--out", str(out),
                 "--quiet"]) == 2
    assert "--section-viscosity: section mesh '24'" in capsys.readouterr().err
    assert main(["steady", "backward-rolling", "--section-viscosity", "24x3", "--out",
                 str(out), "--quiet"]) == 2
    assert "response_time" in capsys.readouterr().err
    assert main(["steady", "light-angle", "--section-elasticity", "--out", str(out),
                 "--quiet"]) == 2
    assert "--section-elasticity needs --section-viscosity" in capsys.readouterr().err
    assert main(["steady", "light-angle", "--section-lag", "--out", str(out), "--quiet"]) == 2
    assert "--section-lag needs --section-viscosity" in capsys.readouterr().err
    assert main(["steady", "light-angle", "--section-viscosity", "24x3", "--section-stations",
                 "0.5,x", "--out", str(out), "--quiet"]) == 2
    assert "--section-stations '0.5,x'" in capsys.readouterr().err
    assert main(["steady", "light-angle", "--section-viscosity", "24x3", "--section-stations",
                 "0.5,1.2", "--out", str(out), "--quiet"]) == 2
    assert "strictly between 0 and 1" in capsys.readouterr().err
    assert not out.exists()


def test_validate_writes_the_report(capsys, tmp_path):
    out = tmp_path / "v"
    assert main(["validate", "fig11", "--quick", "--out", str(out), "--quiet"]) == 0
    text = (out / "report.md").read_text()
    assert "## fig11" in text and "numerical error" in text
    cases = json.loads((out / "report.json").read_text())
    rows = cases[0]["rows"]
    assert [r["light.angle"] for r in rows] == [45.0, 60.0]
    assert all(r["rod_steady_velocity"] > 0 for r in rows)
    # toward the light (from +y, the ground's e_y)
    assert all(abs(r["rod_rolling_direction_deg"] - 90.0) < 1.0 for r in rows)
    assert all(r["rod_status"] == "steady-state" for r in rows)
    # each row takes the stored 3D run of its own scene (validation.reference): the mesh
    # limit where there is one (60 deg), else the finest settled run (45 deg, coarse)
    from validation.reference import reference_for
    from rodmodel.scene import builtin_scene, with_updates

    for r in rows:
        ref = reference_for(with_updates(builtin_scene("light-angle"),
                                         {"light.angle": f"{r['light.angle']} deg"}))
        assert r["fem3d_steady_velocity"] == ref.velocity
        assert ref.mesh in r["fem3d_source"] and "stored" in r["fem3d_source"]
        assert r["rod_vs_fem3d"] == pytest.approx(r["rod_steady_velocity"] / ref.velocity - 1.0)
    assert "mesh-converged; mesh limit" in rows[1]["fem3d_source"]
    assert "not mesh-converged" in rows[0]["fem3d_source"] and "(3D not mesh-converged)" in text
    assert (out / "fig11.png").stat().st_size > 0
