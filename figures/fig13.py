"""Fig. 13: velocity against rod length (8/13/19 mm, light at 60 deg).
Paper: weakly faster as the rod gets longer."""

from pathlib import Path

from figures.common import velocity_curve


def make(out=Path("figures/out"), quick=False):
    vary = "rod.length=8,13" if quick else "rod.length=8,10.5,13,16,19"
    return velocity_curve("fig13", "light-angle", vary, "rod length (mm)", Path(out), quick,
                          paper_note="paper: weakly faster as the rod lengthens")


if __name__ == "__main__":
    import sys

    print(make(quick="--quick" in sys.argv))
