"""Fig. 8: heat, then light from the right: slows, reverses (paper Fig. 8). Rod-model snapshots."""

from pathlib import Path

from figures.common import snapshots

SCENE = "backward-rolling"  # the catalogue scene it draws


def make(out=Path("figures/out"), quick=False, fem3d=None):
    return snapshots("fig08", SCENE, Path(out), quick=quick, fem3d=fem3d, title="heat, then light from the right: slows, reverses (paper Fig. 8)")


if __name__ == "__main__":
    import sys

    print(make(quick="--quick" in sys.argv))
