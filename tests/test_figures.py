"""Every figure script runs (reduced settings) and writes its picture."""

import csv
import json
import math

import numpy as np
import pytest

from figures import FIGURES, make


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_figure_script_runs(name, tmp_path):
    path = make(name, tmp_path, quick=True)
    assert path.exists() and path.stat().st_size > 10_000
    table = tmp_path / f"{name}.csv"
    if name in ("fig11", "fig12", "fig13"):  # the velocity curves mark the stored 3D points
        _check_stored_3d_column(table)
    if name == "fig09":  # and so does Fig. 9, at the 3D point's own radius of curvature
        _check_stored_3d_curvature_points(table)


def _check_stored_3d_curvature_points(table):
    """Fig. 9's 3D columns are the stored points of each row's scene (thermal-curvature
    at the row's diameter and amplitude): the quick grid hits the D = 2.7 mm, -0.05 one."""
    from rodmodel.scene import builtin_scene, with_updates
    from validation.reference import reference_for

    rows = np.loadtxt(table, delimiter=",", ndmin=2)
    found = 0
    for D, amp, _, _, r3, v3 in rows:
        ref = reference_for(with_updates(builtin_scene("thermal-curvature"),
                                         {"rod.diameter": f"{D} mm", "heat.amplitude": amp}))
        if ref is None or not ref.has_velocity:
            assert math.isnan(v3)
        else:
            assert v3 == pytest.approx(1e3 * ref.velocity, rel=1e-12)
            assert r3 == pytest.approx(1e3 * ref.radius_of_curvature, rel=1e-12)
            found += 1
    assert found >= 1


def _check_stored_3d_column(table):
    """Each row's 3D column is the point validation.reference finds for that scene on
    its own (the light-angle scene with the row's value), and the quick grids hit the
    stored 60 deg / 0.58 mm / 13 mm point."""
    from rodmodel.scene import builtin_scene, with_updates
    from validation.maps import parse_vary
    from validation.reference import reference_for

    with table.open() as f:
        rows = list(csv.DictReader(f))
    key = next(iter(rows[0]))  # the index column: the varied field
    base = builtin_scene("light-angle")
    axis = parse_vary(base, f"{key}=" + ",".join(r[key] for r in rows))
    found = 0
    for r, value in zip(rows, axis.values):
        ref = reference_for(with_updates(base, {key: axis.setting(value)}))
        got = float(r["fem3d_reference_velocity"] or "nan")  # pandas writes nan as ""
        if ref is None or not ref.has_velocity:
            assert math.isnan(got)
        else:
            assert got == pytest.approx(ref.velocity, rel=1e-12)
            assert r["fem3d_reference"] == ref.label()
            found += 1
    assert found >= 1


def test_snapshots_with_the_3d_model_beside_the_rod(tmp_path, capsys):
    """`stimroll figures fig03 --quick --fem3d 8x1x8`: both models' snapshots in one
    picture (the 3D run short at quick settings); a velocity curve or a mesh that
    cannot be built is refused by name before any compute."""
    from rodmodel.cli import main

    assert main(["figures", "fig03", "--quick", "--fem3d", "8x1x8", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "fig03.png").stat().st_size > 10_000
    # the 3D run keeps its own run directory; the same command again continues from
    # its checkpoint (here: already at the end, so no step is taken)
    run3d = tmp_path / "fig03-fem3d-8x1x8"
    first = json.loads((run3d / "summary.json").read_text())
    assert first["steps"] > 0 and first["status"] == "completed"
    (tmp_path / "fig03.png").unlink()
    assert main(["figures", "fig03", "--quick", "--fem3d", "8x1x8", "--out", str(tmp_path)]) == 0
    again = json.loads((run3d / "summary.json").read_text())
    assert again["steps"] == 0 and again["simulated_time"] == first["simulated_time"]
    assert (tmp_path / "fig03.png").stat().st_size > 10_000
    capsys.readouterr()
    assert main(["figures", "fig11", "--fem3d", "coarse", "--out", str(tmp_path / "x")]) == 2
    assert "--fem3d: fig11 is a velocity curve" in capsys.readouterr().err
    assert main(["figures", "fig04", "--fem3d", "8-1-8", "--out", str(tmp_path / "x")]) == 2
    assert "--fem3d: unknown mesh preset '8-1-8'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
