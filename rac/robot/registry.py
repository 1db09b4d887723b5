"""The one registry of the robots rac knows: controlled frame, start configuration, locked joints.

Every default that depends on the robot's name is read from :data:`KNOWN_ROBOTS`: the
arm experiments (``rac simulate``, :mod:`rac.experiments.arm`), ``rac bench``, the
viewer's default end-effector frame and the robots a run file is matched against.
Any other URDF needs its frame (and usually a q0) given explicitly.

At the q0 given here (inside the joint limits) the smallest singular value of the
position Jacobian is 0.28 m (Panda, UR5) and 0.19 m (Kinova): away from the arms'
singular sets (``tests/test_arm_experiment.py`` checks both figures).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class KnownRobot:
    """What rac assumes for a robot it knows.

    Attributes:
        frame: the controlled (end-effector) frame.
        q0: a start configuration (model order, rad or m, after locking ``locked_joints``),
            or None where rac has no default start (the robot is not an arm-experiment default).
        locked_joints: joints locked at their neutral value (e.g. Panda's fingers).
    """

    frame: str
    q0: tuple | None = None
    locked_joints: tuple = ()


#: every robot rac knows, by the name ``load_robot`` takes
KNOWN_ROBOTS: dict[str, KnownRobot] = {
    "rpr": KnownRobot("ee"),
    "panda": KnownRobot("panda_hand_tcp", (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8),
                        ("panda_finger_joint1", "panda_finger_joint2")),
    "ur5": KnownRobot("tool0", (0.0, -1.2, 1.5, -1.9, -1.57, 0.0)),
    "ur3": KnownRobot("tool0"),
    "ur10": KnownRobot("tool0"),
    "kinova": KnownRobot("j2s6s200_end_effector", (0.0, 2.9, 1.3, -2.07, 1.4, 0.0)),
}

#: the robots tried, in this order, when a run file does not say which robot it belongs to
RUN_FILE_ROBOTS = ("rpr", "panda", "kinova")


def known_robot(name: str) -> KnownRobot | None:
    """The registry's entry for ``name``, or None for a robot rac does not know."""
    return KNOWN_ROBOTS.get(name)


def arm_defaults() -> dict[str, KnownRobot]:
    """The known robots that have a default start configuration (the arm experiments' arms)."""
    return {k: v for k, v in KNOWN_ROBOTS.items() if v.q0 is not None}
