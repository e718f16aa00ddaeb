"""Fig. 4: rolls toward the light, concave side first (paper Fig. 4). Rod-model snapshots."""

from pathlib import Path

from figures.common import snapshots

SCENE = "phototropic-flat"  # the catalogue scene it draws


def make(out=Path("figures/out"), quick=False, fem3d=None):
    return snapshots("fig04", SCENE, Path(out), quick=quick, fem3d=fem3d, title="rolls toward the light, concave side first (paper Fig. 4)")


if __name__ == "__main__":
    import sys

    print(make(quick="--quick" in sys.argv))
