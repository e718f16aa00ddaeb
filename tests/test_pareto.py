"""validation.pareto: the front on a known set, and a tiny study end to end."""

import csv
import math

import numpy as np
import pytest

from validation.pareto import main, pareto_front


def test_richardson_recovers_order_and_limit():
    """The extrapolation of both convergence studies (rod elements, 3D meshes):
    v(h) = v0 + C h^p sampled at halving sizes and at the 3D presets' uneven ones gives
    back p and v0; levels whose differences change sign are reported as not in the
    asymptotic range (nan)."""
    import math

    from rodmodel.measures import richardson

    for h in ([1.0, 0.5, 0.25], [2 * math.pi / n for n in (16, 24, 32)]):
        for p0 in (1.0, 1.5, 2.0, 3.5):
            p, v0 = richardson(h, [1.3 + 0.4 * x**p0 for x in h])
            assert p == pytest.approx(p0, rel=1e-6) and v0 == pytest.approx(1.3, rel=1e-9)
        assert all(math.isnan(x) for x in richardson(h, [1.0, 1.2, 1.1]))


def test_pareto_front_of_a_known_set():
    wall = [1.0, 2.0, 3.0, 2.0, 0.5, 4.0]
    err = [0.10, 0.05, 0.01, 0.08, 0.20, 0.01]
    # 3 (2 s, 0.08) is beaten by 1 (2 s, 0.05); 5 (4 s, 0.01) by 2 (3 s, 0.01)
    assert pareto_front(wall, err).tolist() == [True, True, True, False, True, False]
    assert pareto_front([1.0], [0.3]).tolist() == [True]
    assert np.all(pareto_front([1.0, 1.0], [0.2, 0.2]))  # equal points beat neither


def test_tiny_study_writes_table_and_plot(tmp_path):
    # rtol = atol = 1e-6: the setting shares its compiled structure with a reference level
    main(["--elements", "4", "--rtol", "1e-6", "--atol", "1e-6", "--integrators", "ros34pw2",
          "--reference-elements", "16", "--measure", "mean_velocity",
          "--set", "run.duration=0.1 s", "--set", "run.output_interval=0.02 s",
          "--out", str(tmp_path)])
    rows = list(csv.DictReader(open(tmp_path / "pareto.csv")))
    assert len(rows) == 2  # reference + one setting
    assert float(rows[0]["error"]) == 0.0
    assert float(rows[1]["velocity_mm_s"]) > 0
    # the setting is the reference's middle level: its error is the extrapolation's
    assert float(rows[1]["error"]) > 0
    assert (tmp_path / "pareto.png").stat().st_size > 0
    assert "Pareto" in (tmp_path / "pareto.md").read_text()


def test_bad_arguments_are_refused_before_compute(capsys):
    with pytest.raises(SystemExit):
        main(["--rtol", "2"])
    assert "rod_model.rtol" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--elements", "2"])
    assert "rod_model.n_elements" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--elements", "16", "--reference-elements", "16"])
    assert "--reference-elements" in capsys.readouterr().err


def test_tiny_fem3d_study_extrapolates_and_resumes(tmp_path, monkeypatch):
    """--model fem3d on meshes of 24-72 hexes, 0.01 s: the reference is the Richardson
    value of its three levels (the order and limit of `richardson`, recomputed here from
    the stored runs), each row's error is measured against it, and a second call reads
    the stored runs instead of running again."""
    import json

    import fem3d.simulate
    from rodmodel.measures import richardson

    args = ["--model", "fem3d", "--meshes", "8x1x2", "--step-tolerances", "3e-3", "1e-3",
            "--reference-meshes", "8x1x2", "16x1x2", "24x1x2", "--window", "0.005", "0.01",
            "--set", "run.output_interval=0.005 s", "--out", str(tmp_path)]
    main(args)
    ref = json.loads((tmp_path / "reference.json").read_text())
    runs = {p.stem: json.loads(p.read_text()) for p in (tmp_path / "runs").glob("*.json")}
    assert len(runs) == 4  # three levels at the scene's tolerance (1e-3) + the 3e-3 row
    levels = [runs[f"{m}_1e-03"]["velocity_mm_s"] for m in ("8x1x2", "16x1x2", "24x1x2")]
    R = 0.29e-3
    order, limit = richardson([2 * math.pi * R / n for n in (8, 16, 24)], levels)
    assert ref["levels"] == levels and ref["time_correction"] == 0.0  # no tighter tol
    assert ref["velocity_mm_s"] == pytest.approx(limit if math.isfinite(limit) else levels[-1])
    rows = list(csv.DictReader(open(tmp_path / "pareto.csv")))
    assert len(rows) == 2
    for r in rows:
        assert float(r["error"]) == pytest.approx(
            abs(float(r["velocity_mm_s"]) / ref["velocity_mm_s"] - 1), rel=1e-9)
    assert (tmp_path / "pareto.png").stat().st_size > 0

    def no_run(*a, **k):
        raise AssertionError("a stored setting was run again")

    monkeypatch.setattr(fem3d.simulate, "simulate", no_run)
    main(args)  # resumes: everything is stored
    assert json.loads((tmp_path / "reference.json").read_text()) == ref
    # a stored run of another window (or scene) is refused, not reused
    other = args[:args.index("--window") + 1] + ["0.0", "0.01"] + args[args.index("--window") + 3:]
    with pytest.raises(SystemExit, match="another scene, setting or window"):
        main(other)


def test_fem3d_study_refuses_bad_settings_before_compute(capsys):
    with pytest.raises(SystemExit):
        main(["--model", "fem3d", "--meshes", "12x1x3"])
    assert "n_around" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--model", "fem3d", "--step-tolerances", "2"])
    assert "fem3d.step_tolerance" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--model", "fem3d", "--reference-meshes", "coarse", "fine", "medium"])
    assert "refining" in capsys.readouterr().err
