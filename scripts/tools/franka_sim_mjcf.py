"""Write an offline MJCF for franka-sim (``FR3_MJCF``) from a Franka URDF (FR3 or Panda).

franka-sim downloads its physics model on first use; pointing ``FR3_MJCF`` at the file this
writes runs it offline. The model it writes is what franka-sim expects of one: joints named
``<prefix>joint1`` ... ``<prefix>joint7`` and a ``<prefix>link7`` body (kept as the URDF names
them); no meshes (visual and collision elements are dropped, so no contacts and no
self-collision reflex); every other movable joint (Panda's fingers) fixed at zero; the URDF's
``<dynamics>`` replaced by a stated rotor armature and viscous damping on the seven arm joints
(the light distal links need armature to be stable at franka-sim's 1 ms step); MuJoCo's
``implicitfast`` integrator. franka-sim itself switches on per-body gravity compensation, so
the robot compensates gravity with this model's masses, as the real arm does with its own.

Run it with the server's Python (it needs only ``mujoco``, not rac)::

    .venv-franka-sim/bin/python scripts/tools/franka_sim_mjcf.py fr3.urdf fr3_offline.xml

Usage: ``franka_sim_mjcf.py URDF OUT [--armature A] [--damping D]`` (kg m², N m s/rad).
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

ARM_JOINT = re.compile(r"^(.*)joint([1-7])$")


def offline_urdf(urdf_text: str) -> tuple[str, list[str]]:
    """(the URDF rewritten for MuJoCo's compiler, the seven arm joint names in order)."""
    root = ET.fromstring(urdf_text)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    for e in root.findall("mujoco"):
        root.remove(e)
    arm = {}
    for j in root.findall("joint"):
        for tag in ("dynamics", "mimic", "safety_controller", "calibration"):
            for e in j.findall(tag):
                j.remove(e)
        for e in list(j):
            if e.tag not in ("origin", "parent", "child", "axis", "limit"):
                j.remove(e)  # non-standard tags (position_based_velocity_limits...)
        if j.get("type") == "fixed":
            continue
        m = ARM_JOINT.match(j.get("name", ""))
        if m is None:  # a finger: fixed at q = 0 (its origin is its pose at zero)
            j.set("type", "fixed")
            for tag in ("axis", "limit"):
                for e in j.findall(tag):
                    j.remove(e)
            continue
        arm[int(m.group(2))] = j.get("name")
    if sorted(arm) != list(range(1, 8)):
        raise SystemExit(f"the URDF has no movable joints <prefix>joint1..7 (found {sorted(arm.values())})")
    names = [arm[i] for i in range(1, 8)]
    prefixes = {n[: -len("joint1")] for n in names}
    if len(prefixes) != 1:
        raise SystemExit(f"the arm joints do not share one prefix: {names}")
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", {"fusestatic": "false", "balanceinertia": "false", "discardvisual": "true",
                                   "inertiafromgeom": "false", "angle": "radian", "strippath": "false"})
    return ET.tostring(root, encoding="unicode"), names


def mjcf(urdf_text: str, armature: float, damping: float) -> str:
    """The MJCF text: compiled from the rewritten URDF, with armature, damping and implicitfast."""
    import mujoco

    text, names = offline_urdf(urdf_text)
    with tempfile.TemporaryDirectory() as d:
        src, out = Path(d) / "arm.urdf", Path(d) / "arm.xml"
        src.write_text(text)
        model = mujoco.MjModel.from_xml_path(str(src))
        mujoco.mj_saveLastXML(str(out), model)
        root = ET.fromstring(out.read_text())
    prefix = names[0][: -len("joint1")]
    if root.find(f".//body[@name='{prefix}link7']") is None:
        raise SystemExit(f"the compiled model has no body {prefix}link7")
    option = root.find("option")
    if option is None:
        option = ET.Element("option")
        root.insert(1, option)
    option.set("integrator", "implicitfast")
    option.set("timestep", "0.001")
    found = 0
    for j in root.iter("joint"):
        if j.get("name") in names:
            j.set("armature", repr(float(armature)))
            j.set("damping", repr(float(damping)))
            j.attrib.pop("frictionloss", None)
            found += 1
    if found != 7:
        raise SystemExit(f"the compiled model has {found} of the 7 arm joints {names}")
    return ET.tostring(root, encoding="unicode")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("urdf", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--armature", type=float, default=0.1, help="rotor armature of the arm joints, kg m^2 (0.1)")
    p.add_argument("--damping", type=float, default=0.5, help="viscous damping of the arm joints, N m s/rad (0.5)")
    a = p.parse_args(argv)
    a.out.write_text(mjcf(a.urdf.read_text(), a.armature, a.damping))
    print(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
