"""validation.stress: the classification of a point, and a tiny sweep end to end."""

from types import SimpleNamespace

import numpy as np
import pytest

from rodmodel.scene import builtin_scene, with_updates
from validation.stress import Sweep, classify, main, run_sweep, write


def _run(v=None, status="completed", finite=True, message=""):
    x = np.zeros((3, 2, 3)) if finite else np.full((3, 2, 3), np.nan)
    return SimpleNamespace(status=status, message=message, x=x,
                           measures={} if v is None else {"mean_velocity": v})


def test_classify():
    scale = 1.0  # m/s
    assert classify(_run(1.00), _run(1.02), scale)[0] == "ok"
    st, diff, msg = classify(_run(1.00), _run(1.20), scale)
    assert st == "unconverged" and np.isclose(diff, 0.2 / 1.2) and "differ" in msg
    # a rod that hardly moves: differences below 0.1% of the speed scale are agreement
    assert classify(_run(1e-4), _run(-2e-4), scale)[0] == "ok"
    assert classify(_run(1e-4), _run(0.05), scale)[0] == "unconverged"
    st, _, msg = classify(_run(status="failed", message="the state became NaN"),
                          _run(1.0), scale)
    assert st == "failed" and "NaN" in msg
    st, _, msg = classify(_run(1.0), _run(status="failed", finite=False, message="x"), scale)
    assert st == "BROKEN" and "refined" in msg


def test_tiny_sweep_end_to_end(tmp_path):
    scene = with_updates(builtin_scene("light-angle"), {
        "rod_model.n_elements": 4, "run.duration": "0.05 s",
        "run.output_interval": "0.01 s", "run.stop_when_steady": False})
    sweep = Sweep("amplitude", "light.amplitude", (-0.05, -0.19), (0.05, 0.19), "|eps*|")
    rows = run_sweep(scene, sweep, log=lambda *a: None)
    assert [r["value"] for r in rows] == [0.05, 0.19]
    assert all(r["status"] in ("ok", "unconverged", "failed") for r in rows)
    assert all(np.isfinite(r["velocity_mm_s"]) for r in rows if r["status"] != "failed")
    paths = write(rows, tmp_path, "tiny")
    assert all(p.stat().st_size > 0 for p in paths)
    assert "| amplitude | 0.19 |" in (tmp_path / "stress.md").read_text()


def test_unknown_sweep_is_refused(capsys):
    with pytest.raises(SystemExit):
        main(["--sweeps", "viscosity"])
    assert "viscosity" in capsys.readouterr().err


def test_tiny_fem3d_sweep_end_to_end(tmp_path):
    """The same sweep through fem3d (an 8x1x4 mesh, 10 ms): each point's refined run
    is a quarter of the step tolerance on the same mesh."""
    from validation.stress import refined_pair

    scene = with_updates(builtin_scene("light-angle"), {
        "run.duration": "0.01 s", "run.output_interval": "0.005 s",
        "run.stop_when_steady": False, "fem3d.mesh": "8x1x4", "fem3d.write_fields": False})
    base, fine = refined_pair(scene, "fem3d")
    assert fine.fem3d.step_tolerance == base.fem3d.step_tolerance / 4
    sweep = Sweep("friction", "ground.friction", (0.5,), (0.5,), "mu")
    rows = run_sweep(scene, sweep, log=lambda *a: None, model="fem3d")
    assert rows[0]["status"] in ("ok", "unconverged") and np.isfinite(rows[0]["velocity_mm_s"])
    write(rows, tmp_path, "tiny", model="fem3d")
    assert "fem3d stress sweeps" in (tmp_path / "stress.md").read_text()


def test_fem3d_sweeps_refuse_what_they_cannot_run(capsys):
    with pytest.raises(SystemExit):
        main(["--model", "fem3d", "--sweeps", "tolerance"])
    assert "tolerance" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--model", "fem3d", "--mesh", "7x1x4"])
    assert "--mesh" in capsys.readouterr().err


def test_a_point_the_3d_model_refuses_is_recorded_not_run(monkeypatch):
    """A sweep point fem3d refuses before compute (here: 4 layers along a 145 mm rod that
    the light would coil) becomes a 'refused' row with the model's message."""
    import fem3d.simulate

    def no_run(*a, **k):
        raise AssertionError("a refused point was run")

    monkeypatch.setattr(fem3d.simulate, "simulate", no_run)
    scene = with_updates(builtin_scene("light-angle"), {"fem3d.mesh": "8x1x4"})
    sweep = Sweep("slenderness", "rod.length", ("145 mm",), (250,), "L/D")
    rows = run_sweep(scene, sweep, log=lambda *a: None, model="fem3d")
    assert rows[0]["status"] == "refused" and "fem3d.mesh" in rows[0]["message"]
