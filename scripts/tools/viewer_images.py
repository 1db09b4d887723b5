"""Make the viewer pictures of README.md and docs/viewer.md (docs/img/) with the viewer and headless Chromium.

    python scripts/tools/viewer_images.py [--out docs/img]

* ``rpr_circle.png``: the paper's run (section 6.6) replayed from its .npz, at t = 9.9 s:
  the RPR arm, the desired circle (green) and the end-effector trace (magenta);
* ``panda.png``: Panda tracking a 0.1 m circle with the adaptive law (position task,
  the docs' torque-loop example) for one lap, replayed at its end.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import rac
from rac.experiments.paper import PaperConfig, run_adaptive
from rac.viz.animate import replay
from rac.viz.meshcat_viewer import MeshcatViewer
from rac.viz.screenshot import screenshot

SIZE = (560, 420)


def shot(viewer: MeshcatViewer, t_anim: float, out: Path, tmp: Path) -> None:
    html = viewer.save_html(tmp / (out.stem + ".html"))
    screenshot(html.as_uri() + f"#t={t_anim}", out, size=SIZE, budget_ms=8000)
    print(f"wrote {out} ({out.stat().st_size / 1e3:.0f} kB)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="docs/img")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        res = run_adaptive(PaperConfig())
        with MeshcatViewer("rpr") as v:
            replay(v, res, fps=30, play=False)
            shot(v, 9.9, out / "rpr_circle.png", tmp)

        robot = rac.load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
        task = rac.Position(robot, "panda_hand_tcp")
        q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
        traj = rac.Circle(center=tuple(task.value(q) - [0.1, 0, 0]), radius=0.1, period=4.0)
        Y = rac.PinocchioRegressor(robot)
        ctrl = rac.AdaptiveController(task, traj, Y, K_r=100 * robot.mass_matrix(q), Gamma_inv=0.02,
                                      gamma=10.0, lam=-1.0, objective=rac.Quadratic(q, 1.0),
                                      theta_hat0=0.8 * Y.parameters_of(robot))
        res = rac.simulate(ctrl, rac.PinocchioPlant(robot, payload_mass=0.5, payload_frame="panda_hand_tcp"), q,
                           duration=4.0, output_period=2e-3)
        with MeshcatViewer(robot) as v:
            replay(v, res, fps=15, play=False)
            shot(v, 3.95, out / "panda.png", tmp)


if __name__ == "__main__":
    main()
