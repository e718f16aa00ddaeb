"""Fig. 12: velocity against rod diameter (0.58/0.76/1.32 mm, light at 60 deg).
Paper: slower as the rod thickens (same penetration depth d = R scaling, less bend)."""

from pathlib import Path

from figures.common import velocity_curve


def make(out=Path("figures/out"), quick=False):
    vary = "rod.diameter=0.58,0.76" if quick else "rod.diameter=0.58,0.76,1.0,1.32"
    return velocity_curve("fig12", "light-angle", vary, "rod diameter (mm)", Path(out), quick,
                          paper_note="paper: velocity falls as the diameter grows")


if __name__ == "__main__":
    import sys

    print(make(quick="--quick" in sys.argv))
