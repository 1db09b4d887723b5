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
        task: the arm experiment's default task (``"position"``; the RPR's ``"planar"``).
        objective: the default null-space H (None: ``"quadratic"``; the RPR's: the paper's H).
        radius, period, duration, center: the default circle (m, s), run length (s) and circle centre
            (None: the experiments' defaults 0.1 m, 4 s, 4 s, and the centre at x(q0) - radius along x).
    """

    frame: str
    q0: tuple | None = None
    locked_joints: tuple = ()
    task: str = "position"
    radius: float | None = None
    period: float | None = None
    duration: float | None = None
    center: tuple | None = None
    objective: str | None = None


#: every robot rac knows, by the name ``load_robot`` takes
KNOWN_ROBOTS: dict[str, KnownRobot] = {
    # the paper's arm, task and run (section 6.2): q(0) = (r1, φ1, φ2) = (0.3, 0.7, -0.7) in rac's order
    # (φ1, r1, φ2) (ERRATA item 1), the circle of radius 0.2 m through (0.83, 0.19), period 5 s, 10 s
    "rpr": KnownRobot("ee", (0.7, 0.3, -0.7), task="planar", radius=0.2, period=5.0, duration=10.0,
                      center=(0.63, 0.19), objective="paper"),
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
