"""Fig. 9: heat-driven LCE rods (70 mm, D = 2.7/4.2/5.4 mm): velocity against radius of
curvature, moved along by the heat amplitude. Paper: velocity falls as the radius of
curvature grows; the thinner rod reaches a given velocity at a smaller radius."""

from pathlib import Path

from figures.common import curvature_curves


def make(out=Path("figures/out"), quick=False):
    diam = [2.7] if quick else [2.7, 4.2, 5.4]
    # the full amplitudes include those of the stored 3D points (-0.05, -0.08; -0.03 to come)
    amps = [-0.03, -0.05] if quick else [-0.02, -0.03, -0.05, -0.08, -0.1]
    return curvature_curves("fig09", "thermal-curvature", diam, amps, Path(out), quick,
                            note="paper: v falls with radius of curvature (Fig. 9)")


if __name__ == "__main__":
    import sys

    print(make(quick="--quick" in sys.argv))
