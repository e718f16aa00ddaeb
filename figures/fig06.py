"""Fig. 6: 2/3 lit: turns clockwise while rolling (paper Fig. 6: about 45 deg). Rod-model snapshots."""

from pathlib import Path

from figures.common import snapshots

SCENE = "steering"  # the catalogue scene it draws


def make(out=Path("figures/out"), quick=False, fem3d=None):
    return snapshots("fig06", SCENE, Path(out), quick=quick, fem3d=fem3d, title="2/3 lit: turns clockwise while rolling (paper Fig. 6: about 45 deg)")


if __name__ == "__main__":
    import sys

    print(make(quick="--quick" in sys.argv))
