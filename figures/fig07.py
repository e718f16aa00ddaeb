"""Fig. 7: heat from below arches it; after a push it rolls to its convex side (paper Fig. 7). Rod-model snapshots."""

from pathlib import Path

from figures.common import snapshots

SCENE = "heat-push"  # the catalogue scene it draws


def make(out=Path("figures/out"), quick=False, fem3d=None):
    return snapshots("fig07", SCENE, Path(out), quick=quick, fem3d=fem3d, title="heat from below arches it; after a push it rolls to its convex side (paper Fig. 7)")


if __name__ == "__main__":
    import sys

    print(make(quick="--quick" in sys.argv))
