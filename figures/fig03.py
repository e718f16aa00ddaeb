"""Fig. 3: light at 45 deg bends the rod toward the light (paper Fig. 3). Rod-model snapshots."""

from pathlib import Path

from figures.common import snapshots

SCENE = "fig3-static-bend"  # the catalogue scene it draws


def make(out=Path("figures/out"), quick=False, fem3d=None):
    return snapshots("fig03", SCENE, Path(out), quick=quick, fem3d=fem3d, title="light at 45 deg bends the rod toward the light (paper Fig. 3)")


if __name__ == "__main__":
    import sys

    print(make(quick="--quick" in sys.argv))
