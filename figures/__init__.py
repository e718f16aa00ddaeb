"""Scripts that regenerate the paper's figures from our models (one module per figure).

    stimroll figures [NAME ...] [--quick] [--out DIR]
    python -m figures.fig11 [--quick]
"""

FIGURES = {f"fig{n:02d}": f"figures.fig{n:02d}" for n in range(3, 14)}


def make(name: str, out, quick: bool = False):
    import importlib

    if name not in FIGURES:
        raise KeyError(f"no figure {name!r}; figures: {sorted(FIGURES)}")
    return importlib.import_module(FIGURES[name]).make(out, quick=quick)
