"""``--view`` for the commands that simulate (``rac reproduce``, ``rac simulate``).

A command adds the options with :func:`add_view_argument` and, around its
simulation, does::

    view = start_view(args, robot, trajectory=traj, duration=T, q0=q0, frame=frame)
    res = simulate(..., on_sample=view.chain(progress))   # just `progress` without --view
    view.finish()

Nothing here imports meshcat unless ``--view`` is given; without the viewer extra,
``--view`` fails before the run with one line saying how to install it.
"""

from __future__ import annotations

import sys

import numpy as np

from ._args import nonnegative_float, positive_int

#: seconds an interactive command waits for a browser before it starts the run
DEFAULT_WAIT = 30.0


def add_view_argument(parser) -> None:
    """Add ``--view``, ``--view-host``, ``--view-port`` and ``--view-wait`` to a command's parser."""
    g = parser.add_argument_group("live viewer (needs the viewer extra: pip install 'rac[viewer]')")
    g.add_argument("--view", action="store_true", help="stream the run to a meshcat viewer in the browser")
    g.add_argument("--view-host", default="127.0.0.1", help="interface of the viewer's page (default 127.0.0.1)")
    g.add_argument("--view-port", type=positive_int, default=None,
                   help="port of the viewer's page (default: a free one)")
    g.add_argument("--view-wait", type=nonnegative_float, default=None,
                   help=f"seconds to wait for a browser before the run (default {DEFAULT_WAIT:g} when the "
                        "terminal is interactive, else 0)")


class LiveView:
    """A viewer session around one simulation (or nothing, without ``--view``).

    Attributes:
        on_sample: the ``on_sample`` callback to pass to the simulator, or None.
        viewer: the :class:`~rac.viz.MeshcatViewer`, or None.
    """

    def __init__(self, viewer=None, publisher=None, hold: bool = False):
        self.viewer, self.publisher, self.hold = viewer, publisher, hold
        self.on_sample = publisher

    def chain(self, other):
        """An ``on_sample`` callback calling ``other`` (e.g. a progress line; may be None)
        and then the viewer's publisher: ``other`` itself without a viewer."""
        if self.publisher is None:
            return other
        if other is None:
            return self.publisher
        pub = self.publisher

        def both(t, sample):
            other(t, sample)
            pub(t, sample)

        return both

    def finish(self) -> None:
        """Send the last state, report, keep the page up until Enter when interactive, and stop the server."""
        if self.viewer is None:
            return
        try:
            self.publisher.flush()
            state = f"dropped ({self.publisher.failed})" if self.publisher.failed else "ok"
            print(f"viewer: {self.publisher.frames} frames sent, {state}", flush=True)
            if self.hold and self.publisher.failed is None:
                try:
                    input(f"viewer: {self.viewer.url} stays open; press Enter to close it ")
                except EOFError:
                    pass
                except KeyboardInterrupt as exc:  # Ctrl-C closes it; SIGTERM/SIGHUP (main.Terminated) end rac
                    if getattr(exc, "signum", None) is not None:
                        raise
        finally:
            self.close()

    def close(self) -> None:
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None


def start_view(args, robot, *, trajectory=None, duration: float | None = None, q0=None,
               frame: str | None = None, title: str | None = None) -> LiveView:
    """Open a viewer for ``args.view`` (else return an inactive :class:`LiveView`).

    Args:
        args: the parsed command line (``view``, ``view_host``, ``view_port``, ``view_wait``).
        robot: the simulated robot (a :class:`~rac.robot.Robot` or a source name).
        trajectory: the desired path, drawn over [0, duration].
        duration: simulated time, s (the last sample is always sent).
        q0: the initial configuration (n,).
        frame: the end-effector frame.
        title: the run (robot, task, controller) for the page's overlay.
    """
    if not getattr(args, "view", False):
        return LiveView()
    from ..viz.meshcat_viewer import MeshcatViewer
    from ..viz.server import wait_for_browser
    from ..viz.stream import LivePublisher, path_points

    viewer = MeshcatViewer(robot, frame=frame, host=args.view_host, port=args.view_port)
    try:
        q0 = viewer.robot.neutral() if q0 is None else np.asarray(q0, float)
        path = None
        if trajectory is not None and duration:
            path = viewer.to_world(path_points(trajectory, 0.0, float(duration)))
        viewer.frame_camera([q0], path)
        if path is not None:
            viewer.set_path(path)
        viewer.display(q0)
        viewer.set_overlay(title=title or viewer.robot.name, t=0.0,
                           **({"t_end": float(duration)} if duration else {}))
        interactive = sys.stdin.isatty()
        wait = args.view_wait if args.view_wait is not None else (DEFAULT_WAIT if interactive else 0.0)
        print(f"viewer: open {viewer.url}", flush=True)
        if wait > 0:
            print(f"viewer: waiting up to {wait:g} s for a browser to show the scene ...", flush=True)
            wait_for_browser(viewer.server, wait)
        pub = LivePublisher(viewer, trajectory=trajectory, t_end=duration)
    except BaseException:
        viewer.close()
        raise
    return LiveView(viewer, pub, hold=interactive)


def paper_view(args, cfg) -> LiveView:
    """:func:`start_view` for the paper's run (the RPR arm, its circle, its q(0))."""
    if not getattr(args, "view", False):
        return LiveView()
    from ..robot.rpr import from_paper

    return start_view(args, "rpr", trajectory=cfg.circle(), duration=cfg.duration,
                      q0=from_paper(np.asarray(cfg.q0_paper, float)), frame="ee",
                      title="rpr \u00b7 planar position task (paper, section 6.2) \u00b7 adaptive controller")
