"""validation.pareto: the front on a known set, and a tiny study end to end."""

import csv

import numpy as np
import pytest

from validation.pareto import main, pareto_front, richardson


def test_richardson_recovers_a_known_limit():
    # v(h) = 2 + 0.3 h^1.5 at h = 1, 1/2, 1/4
    values = [2 + 0.3 * h**1.5 for h in (1.0, 0.5, 0.25)]
    limit, order = richardson(values)
    assert np.isclose(limit, 2.0) and np.isclose(order, 1.5)
    assert richardson([1.0, 1.2, 1.1]) == (1.1, pytest.approx(float("nan"), nan_ok=True))


def test_pareto_front_of_a_known_set():
    wall = [1.0, 2.0, 3.0, 2.0, 0.5, 4.0]
    err = [0.10, 0.05, 0.01, 0.08, 0.20, 0.01]
    # 3 (2 s, 0.08) is beaten by 1 (2 s, 0.05); 5 (4 s, 0.01) by 2 (3 s, 0.01)
    assert pareto_front(wall, err).tolist() == [True, True, True, False, True, False]
    assert pareto_front([1.0], [0.3]).tolist() == [True]
    assert np.all(pareto_front([1.0, 1.0], [0.2, 0.2]))  # equal points beat neither


def test_tiny_study_writes_table_and_plot(tmp_path):
    # rtol 1e-6: the setting shares its compiled structure with a reference level
    main(["--elements", "4", "--rtol", "1e-6", "--integrators", "ros34pw2",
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
