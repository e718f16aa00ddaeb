"""Fig. 10: nylon fibre (130 mm, D = 0.6 mm, E = 100 MPa) heated from below: velocity
against radius of curvature. Paper: velocity rises with curvature."""

from pathlib import Path

from figures.common import curvature_curves


def make(out=Path("figures/out"), quick=False):
    amps = [-0.005, -0.01] if quick else [-0.003, -0.005, -0.008, -0.012, -0.018]
    return curvature_curves("fig10", "nylon", [0.6], amps, Path(out), quick,
                            note="paper: v rises with curvature (Fig. 10)")


if __name__ == "__main__":
    import sys

    print(make(quick="--quick" in sys.argv))
