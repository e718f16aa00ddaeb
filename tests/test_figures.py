"""Every figure script runs (reduced settings) and writes its picture."""

import pytest

from figures import FIGURES, make


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_figure_script_runs(name, tmp_path):
    path = make(name, tmp_path, quick=True)
    assert path.exists() and path.stat().st_size > 10_000
