"""The ``rac info`` command."""

from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("info", help="load a robot and print its model summary and base parameters")
    p.add_argument("robot", nargs="?", default="rpr", help="'rpr', a URDF path or an example-robot-data name")
    p.add_argument("--lock", nargs="*", help="joints to lock at their neutral position")
    p.add_argument("--assume-zero", action="store_true", help="treat parameters that are zero in the URDF as known")
    p.set_defaults(func=run)


def run(a) -> int:
    from ..robot import load_robot
    from ..robot.regressor import base_parameters

    robot = load_robot(a.robot, locked_joints=a.lock or ())
    print(robot.summary())
    bp = base_parameters(robot, assume_zero="model" if a.assume_zero else None)
    print(f"  base parameters: {bp.n_base} of {10 * robot.nq} standard"
          + (" (parameters that are zero in the URDF taken as known)" if a.assume_zero else ""))
    for line in bp.describe():
        print(f"    {line}")
    return 0
