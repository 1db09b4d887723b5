#!/usr/bin/env python
"""Your own URDF: load a file, pick the controlled frame, run the adaptive law on it.

Give a file and a frame (and, for MuJoCo, an arm whose inertias MuJoCo accepts):

    python scripts/own_urdf.py my_arm.urdf --frame tool --task planar

Without arguments the script writes a small 4-joint planar arm to a temporary folder
and uses that (frame "tip", planar task: 2 degrees of redundancy), on both plants: the
Pinocchio plant and MuJoCo, which compiles the same file and is checked against
Pinocchio's model when it loads.
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

from rac.experiments.arm import ArmConfig, run_arm


def _link(name: str, length: float, mass: float) -> str:
    i_end = mass * length**2 / 12
    return f"""  <link name="{name}">
    <inertial><origin xyz="{length / 2} 0 0"/><mass value="{mass}"/>
      <inertia ixx="{mass * 1e-4}" ixy="0" ixz="0" iyy="{i_end}" iyz="0" izz="{i_end}"/></inertial>
  </link>"""


def four_link_urdf(folder: Path) -> Path:
    """A planar 4R arm (links 0.3 m, 1 kg) about z, gravity along -z (so g(q) = 0 in the plane)."""
    parts = ['<?xml version="1.0"?>', '<robot name="planar4">', '  <link name="base"/>']
    parent, offset = "base", 0.0
    for k in range(4):
        parts.append(f"""  <joint name="j{k + 1}" type="revolute"><parent link="{parent}"/><child link="l{k + 1}"/>
    <origin xyz="{offset} 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="50" velocity="3"/></joint>""")
        parts.append(_link(f"l{k + 1}", 0.3, 1.0))
        parent, offset = f"l{k + 1}", 0.3
    parts.append("""  <joint name="tip_joint" type="fixed"><parent link="l4"/><child link="tip"/>
    <origin xyz="0.3 0 0"/></joint>
  <link name="tip"/>
</robot>""")
    path = folder / "planar4.urdf"
    path.write_text("\n".join(parts) + "\n")
    return path


def run(urdf: str | None = None, frame: str = "tip", task: str = "planar", q0=None, verbose: bool = True) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        if urdf is None:
            urdf = str(four_link_urdf(Path(tmp)))
            q0 = q0 or (0.3, 0.6, 0.6, 0.6)
        cfg = ArmConfig(robot=urdf, frame=frame, task=task, q0=None if q0 is None else tuple(q0), radius=0.05,
                        rate=1000.0, payload=0.5, theta_scale=0.8, duration=4.0)
        rows = {}
        for plant in ("pinocchio", "mujoco"):
            r = run_arm(replace(cfg, plant=plant))
            rows[plant] = r.metrics
            if verbose:
                m = r.metrics
                print(f"{Path(urdf).name} on the {plant} plant: max |e| {m['e_max'] * 1e3:.3f} mm, RMS over the "
                      f"run {m['e_rms_last_5s'] * 1e3:.3f} mm" + (" (diverged)" if r.failure else ""))
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("urdf", nargs="?", help="a URDF file (default: a generated 4-joint planar arm)")
    ap.add_argument("--frame", default="tip")
    ap.add_argument("--task", default="planar", choices=["planar", "position", "pose"])
    ap.add_argument("--q0", type=float, nargs="*")
    a = ap.parse_args()
    run(a.urdf, a.frame, a.task, a.q0)
