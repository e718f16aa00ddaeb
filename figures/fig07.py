"""Fig. 7: heat from below arches it; after a push it rolls to its convex side (paper Fig. 7). Rod-model snapshots."""

from pathlib import Path

from figures.common import snapshots


def make(out=Path("figures/out"), quick=False, fem3d=None):
    return snapshots("fig07", "heat-push", Path(out), quick=quick, fem3d=fem3d, title="heat from below arches it; after a push it rolls to its convex side (paper Fig. 7)")


if __name__ == "__main__":
    import sys

    print(make(quick="--quick" in sys.argv))
