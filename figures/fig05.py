"""Fig. 5: climbs a 5 deg slope toward the light (paper Fig. 5). Rod-model snapshots."""

from pathlib import Path

from figures.common import snapshots

SCENE = "phototropic-incline"  # the catalogue scene it draws


def make(out=Path("figures/out"), quick=False, fem3d=None):
    return snapshots("fig05", SCENE, Path(out), quick=quick, fem3d=fem3d, title="climbs a 5 deg slope toward the light (paper Fig. 5)")


if __name__ == "__main__":
    import sys

    print(make(quick="--quick" in sys.argv))
