"""Generated serial chains: fixed-base arms of any number of revolute joints, for scaling studies.

:func:`serial_chain` builds an n-joint chain as a Pinocchio model (no URDF): joint axes cycling
z, y, x, y, links 0.1–0.3 m long along the previous joint's z, bodies of 0.3–2 kg with their
centre of mass offset from the axis, an end frame ``"ee"`` at the tip. The numbers come from a
seeded generator, so a chain is the same on every machine. ``rac bench --joints`` times the
controller step on such chains (n = 4 … 30); ``tests/test_native_plant.py`` checks the native
step's dynamic-size path on them.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .. import _checks as chk
from .model import Robot

#: the end frame of a generated chain
END_FRAME = "ee"

_AXES = (pin.JointModelRZ, pin.JointModelRY, pin.JointModelRX, pin.JointModelRY)


def serial_chain(n: int, seed: int = 0) -> Robot:
    """An n-joint revolute serial chain (n >= 1) with its end frame ``"ee"``.

    Joint i turns about z, y, x, y (cycling); its link is 0.1–0.3 m along z with a small
    sideways offset, its body 0.3–2 kg with the centre of mass inside the link and a positive
    definite inertia; position limits ±3 rad, velocity 10 rad/s, effort 500 N m; gravity −9.81 z.

    Raises:
        ArgumentError: n not an integer >= 1.
    """
    n = chk.integer(n, "n", 1)
    rng = np.random.default_rng(seed)
    model = pin.Model()
    model.name = f"chain{n}"
    parent, length = 0, 0.0
    for i in range(n):
        offset = np.array([rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), length])
        parent = model.addJoint(parent, _AXES[i % len(_AXES)](), pin.SE3(np.eye(3), offset), f"joint{i + 1}")
        length = rng.uniform(0.1, 0.3)
        mass = rng.uniform(0.3, 2.0)
        com = np.array([rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01), rng.uniform(0.3, 0.7) * length])
        radius = 0.04
        I = mass * np.diag([(3 * radius**2 + length**2) / 12, (3 * radius**2 + length**2) / 12, radius**2 / 2])
        model.appendBodyToJoint(parent, pin.Inertia(mass, com, I), pin.SE3.Identity())
    model.addFrame(pin.Frame(END_FRAME, parent, pin.SE3(np.eye(3), np.array([0.0, 0.0, length])), pin.OP_FRAME))
    model.lowerPositionLimit = np.full(n, -3.0)
    model.upperPositionLimit = np.full(n, 3.0)
    model.velocityLimit = np.full(n, 10.0)
    model.effortLimit = np.full(n, 500.0)
    return Robot(model=model, data=model.createData(), name=f"chain{n}", source=f"rac.robot.chains.serial_chain({n})")


def chain_configuration(n: int, seed: int = 0) -> np.ndarray:
    """A bent, non-singular configuration (n,) of :func:`serial_chain` (0.3–0.6 rad per joint)."""
    rng = np.random.default_rng(seed + 1)
    return rng.uniform(0.3, 0.6, chk.integer(n, "n", 1)) * np.where(np.arange(n) % 2, -1.0, 1.0)
