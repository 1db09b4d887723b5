"""The ``rac view`` command: replay a saved run or animate a self-motion in meshcat.

* ``rac view RUN.npz``: the run as a meshcat animation in a live viewer (its URL is
  printed; play/pause in the page's "Animations" panel), kept up until Enter/Ctrl-C;
* ``rac view RUN.npz --html FILE``: the same animation as one offline HTML file;
* ``rac view --self-motion [ROBOT]``: the arm moving with its end-effector fixed.
"""

from __future__ import annotations

import sys
import time

SELF_MOTION_Q0 = {
    # the paper's q(0) (section 6.2) in rac's joint order (phi1, r1, phi2)
    "rpr": (0.7, 0.3, -0.7),
    # Franka's "ready" pose
    "panda": (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398),
}
#: joints locked for the self-motion (a gripper's fingers are not part of the arm)
SELF_MOTION_LOCK = {"panda": ("panda_finger_joint1", "panda_finger_joint2")}


DESCRIPTION = """\
  rac view RUN.npz                 replay the run in a live viewer (URL printed; play/pause and
                                   speed under Open Controls > Animations), until Enter or Ctrl-C
  rac view RUN.npz --html FILE     the same animation as one offline HTML file (it loads paused, then
                                   plays; --paused: waits for a click on play)
  rac view --self-motion [ROBOT]   the arm moving with its end-effector fixed (default rpr)"""


def add_parser(sub) -> None:
    import argparse

    from ._args import finite_float, nonnegative_float, positive_float, positive_int

    p = sub.add_parser("view", help="replay a saved run (.npz) or a self-motion in meshcat (live or as HTML)",
                       description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", nargs="?", help="a run saved by rac reproduce / rac simulate --out (.npz)")
    p.add_argument("--self-motion", dest="self_motion", nargs="?", const="rpr", metavar="ROBOT",
                   help="animate the self-motion of ROBOT (default rpr) at a fixed end-effector")
    p.add_argument("--robot", help="the run's robot, if rac cannot tell from its joint names")
    p.add_argument("--frame", help="end-effector frame (default: the robot's usual one)")
    p.add_argument("--html", metavar="FILE", help="write a standalone HTML animation instead of serving it")
    p.add_argument("--paused", action="store_true",
                   help="--html: once loaded the page waits for a click on play (default: it plays)")
    p.add_argument("--fps", type=positive_float, default=30.0, help="animation frames per second (default 30)")
    p.add_argument("--speed", type=positive_float, default=1.0,
                   help="simulated seconds per second of animation (default 1)")
    p.add_argument("--task", choices=["planar", "position", "pose"],
                   help="self-motion: the task held fixed (default: planar for planar arms, else pose)")
    p.add_argument("--q0", type=finite_float, nargs="*",
                   help="self-motion: start configuration, rac's joint order (default: the paper's q(0) "
                        "for rpr, the ready pose for panda, else neutral)")
    p.add_argument("--direction", type=finite_float, nargs="*",
                   help="self-motion: joint-space direction to start along (projected on the null space)")
    p.add_argument("--host", default="127.0.0.1", help="interface of the viewer's page (default 127.0.0.1)")
    p.add_argument("--port", type=positive_int, help="port of the viewer's page (default: a free one)")
    p.add_argument("--hold", type=nonnegative_float,
                   help="seconds to keep the live viewer up (default: until Enter or Ctrl-C)")
    p.set_defaults(func=run)


def run(a) -> int:
    if (a.run is None) == (a.self_motion is None):
        from ..errors import ArgumentError

        raise ArgumentError("rac view needs a run file (RUN.npz) or --self-motion [ROBOT], not both or neither")
    from ..viz.server import require_meshcat

    require_meshcat()  # one line saying how to install the extra, before any work
    if a.html:
        from ..io import check_output_file

        check_output_file(a.html, "--html")  # an unwritable place fails here, before the work
    elif a.paused:
        from ..errors import ArgumentError

        raise ArgumentError("--paused is for an exported page: give --html FILE too")
    if a.run is not None:
        viewer, nframes, what = _replay(a)
    else:
        viewer, nframes, what = _self_motion(a)
    try:
        if a.html:
            from ..errors import OutputPathError
            from ..viz.page import expected_load_seconds

            try:
                path = viewer.save_html(a.html, autoplay=not a.paused)
            except OSError as exc:  # e.g. the disk filled up while writing
                raise OutputPathError(f"--html = {a.html!r}: cannot write the file ({exc.strerror or exc})") from None
            size = path.stat().st_size
            lo, hi = expected_load_seconds(size)
            then = "waits for a click on play" if a.paused else "plays"
            print(f"wrote {path} ({size / 1e6:.1f} MB): {what}, {nframes} frames; open it in a browser (works "
                  f"offline): it loads in about {lo:.0f}-{hi:.0f} s, paused, then {then}")
            return 0
        print(f"viewer: open {viewer.url}")
        print(f"{what}, {nframes} frames; the page draws the scene, then plays; play/pause: "
              "'Open Controls' > Animations", flush=True)
        _hold(a.hold)
        return 0
    finally:
        viewer.close()


def _replay(a):
    from ..viz.animate import replay
    from ..viz.meshcat_viewer import MeshcatViewer
    from ..viz.runfile import load_run, robot_for_run

    res = load_run(a.run)
    robot = robot_for_run(res, a.run, a.robot)
    viewer = MeshcatViewer(robot, frame=a.frame, host=a.host, port=a.port)
    try:
        n = replay(viewer, res, fps=a.fps, speed=a.speed)
    except BaseException:
        viewer.close()
        raise
    return viewer, n, f"replay of {a.run} ({res.t[-1]:.3g} s at speed {a.speed:g})"


def _self_motion(a):
    import numpy as np

    from ..robot import load_robot
    from ..task.tasks import make_task
    from ..viz.animate import animate_self_motion
    from ..viz.meshcat_viewer import MeshcatViewer, default_frame, is_planar
    from ..viz.selfmotion import animation_path

    name = a.self_motion
    robot = load_robot(name, with_geometry=True, locked_joints=SELF_MOTION_LOCK.get(name, ()))
    frame = a.frame or default_frame(robot)
    planar = is_planar(robot, frame)
    kind = a.task or ("planar" if planar else "pose" if robot.nq > 6 else "position")
    task = make_task(kind, robot, frame)
    if a.q0:
        q0 = robot.check_q(a.q0, "--q0")
    else:
        q0 = np.asarray(SELF_MOTION_Q0.get(name, robot.neutral()), dtype=float)
    path = animation_path(task, q0, direction=a.direction or None)
    viewer = MeshcatViewer(robot, frame=frame, host=a.host, port=a.port, planar=planar)
    try:
        n = animate_self_motion(viewer, path, task.value(q0), fps=a.fps, speed=a.speed, pose=kind == "pose")
        viewer.set_overlay(title=f"{robot.name} \u00b7 self-motion \u00b7 {kind} task at {frame} fixed",
                           info="t: time along the self-motion")
    except BaseException:
        viewer.close()
        raise
    ends = "a closed loop" if path.closed else \
        "ends: " + ", ".join(path.stop_reasons[b].split(":")[0] for b in ("backward", "forward"))
    return viewer, n, (f"self-motion of {robot.name} ({kind} task at {frame} fixed, r = {task.r}; "
                       f"joint-space length {path.length:.3g}, {ends}; max task error {path.residual_max:.1e})")


def _hold(seconds: float | None) -> None:
    if seconds is not None:
        time.sleep(max(0.0, seconds))
        return
    try:
        if sys.stdin.isatty():
            input("press Enter to stop the viewer ")
        else:
            print("viewer running; Ctrl-C to stop", flush=True)
            while True:
                time.sleep(3600)
    except EOFError:
        pass
    except KeyboardInterrupt as exc:  # Ctrl-C ends the hold; SIGTERM/SIGHUP (main.Terminated) end rac
        if getattr(exc, "signum", None) is not None:
            raise
