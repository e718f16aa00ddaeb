"""Fig. 11: velocity against light angle (13 mm, D = 0.58 mm, rho = 1.1e6). The paper's
text gives 1.35 mm/s near 60 deg (the FE maximum) and no rolling at 90 deg; our damping
is calibrated to the 60 deg point (validation.calibrate), so the rest is prediction."""

from pathlib import Path

from figures.common import velocity_curve


def make(out=Path("figures/out"), quick=False):
    vary = "light.angle=30,60" if quick else "light.angle=15:90:16"
    return velocity_curve("fig11", "light-angle", vary, "light angle above the ground (deg)",
                          Path(out), quick,
                          paper_points=[(60.0, 1.35, "paper FE (text): 1.35 mm/s at 60 deg"),
                                        (90.0, 0.0, None)],
                          paper_note="paper: fastest near 60 deg, no rolling at 90 deg")


if __name__ == "__main__":
    import sys

    print(make(quick="--quick" in sys.argv))
