"""Live streaming of a running simulation to a :class:`~rac.viz.MeshcatViewer`.

:class:`LivePublisher` is both the ``on_sample(t, sample)`` callback of
:func:`rac.simulate` / :func:`rac.simulate_sampled` and, through :meth:`publish`,
the viewer of a user's own torque loop. It is throttled to the display rate: each
call costs a clock read (and, every ``trace_period`` of simulated time, one forward
kinematics for the trace); the arm, the target, the frames and the newest piece of
the trace are sent at most ``fps`` times per second of wall-clock time, pipelined
(the simulation does not wait for the server's answers; while too many are
outstanding, frames are skipped).

A viewer that goes away (server stopped, browser closed, command timing out) never
stops the simulation: the publisher warns once and drops every later frame.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from ..errors import ViewerError
from .meshcat_viewer import MeshcatViewer


class LivePublisher:
    """Send a running simulation to a viewer, at most ``fps`` frames per second.

    Args:
        viewer: the viewer (its camera should already frame the arm, see
            :meth:`MeshcatViewer.frame_camera`).
        fps: largest number of frames sent per second of wall-clock time.
        trace_period: simulated time between two points of the end-effector trace, s.
        trajectory: the desired path (``sample(t) -> (x_d, ẋ_d, ẍ_d)``); when it returns
            an SE3 (pose task) the desired frame is drawn as a triad.
        pose: draw the actual end-effector frame as a triad (default: when the
            trajectory is a pose trajectory).
        t_end: the last sample's time, s: that sample is always sent.
        piece_points: trace points per piece (a piece is re-sent while it grows).
        trace_batch: the trace is re-sent once it has this many new points (and at the end).
        max_pending: a frame is skipped while more frames than this are still
            unanswered by the server (it or the browsers are behind).
        timeout: seconds the viewer may take to answer one command while streaming;
            a slower or vanished server drops the viewer (the run goes on).
        clock: wall-clock function, s (for tests).

    Attributes:
        frames: number of frames sent.
        skipped: frames not sent because the server was behind.
        busy: wall-clock time spent in :meth:`publish`, s (what streaming cost the loop).
        busy_cpu: CPU time of the calling thread spent in :meth:`publish`, s.
        failed: why the viewer was dropped, or None.
    """

    def __init__(self, viewer: MeshcatViewer, *, fps: float = 30.0, trace_period: float = 0.01,
                 trajectory=None, pose: bool | None = None, t_end: float | None = None, piece_points: int = 50,
                 trace_batch: int = 5, max_pending: int = 3, timeout: float = 2.0, clock=time.perf_counter):
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a finite number > 0, got {fps}")
        if not (np.isfinite(trace_period) and trace_period >= 0):
            raise ValueError(f"trace_period must be a finite number >= 0 (s), got {trace_period}")
        if int(piece_points) < 2:
            raise ValueError(f"piece_points must be an integer >= 2, got {piece_points}")
        self.viewer = viewer
        viewer.set_timeout(timeout)
        viewer.pipeline(True)
        self.max_pending = int(max_pending)
        self.skipped = 0
        self._clock = clock
        self.min_interval = 1.0 / fps
        self.trace_period = float(trace_period)
        self.trajectory = trajectory
        self._pose_traj = False
        if trajectory is not None:
            self._pose_traj = hasattr(trajectory.sample(0.0)[0], "rotation")
        self.pose = self._pose_traj if pose is None else bool(pose)
        self.t_end = t_end
        self.piece_points = int(piece_points)
        self.frames = 0
        self.busy = 0.0
        self.busy_cpu = 0.0
        self.failed: str | None = None
        self._next_wall = 0.0
        self._next_trace_t = -np.inf
        self._piece: list[np.ndarray] = []
        self._piece_index = 0
        self._piece_dirty = False
        self._piece_sent = 0
        self.trace_batch = int(trace_batch)
        self._last = None  # (t, q, x_d) of the newest sample

    # -- the two entry points -------------------------------------------------------------
    def __call__(self, t: float, sample) -> None:
        """``on_sample(t, sample)`` for :func:`rac.simulate` and :func:`rac.simulate_sampled`."""
        self.publish(t, sample.q, getattr(sample.output, "x_d", None))

    def publish(self, t: float, q, x_d=None, *, force: bool = False) -> bool:
        """Offer the state at time t (q (n,), optional x_d (2,) or (3,)) to the viewer.

        Returns True if a frame was sent now (at most ``fps`` per second, the last
        sample at ``t_end`` and ``force=True`` always are), False if it was skipped or
        the viewer is gone. Never raises because of the viewer.
        """
        if self.failed is not None:
            return False
        t_in, c_in = self._clock(), time.thread_time()
        try:
            return self._publish(t, q, x_d, force, t_in)
        finally:
            self.busy += self._clock() - t_in
            self.busy_cpu += time.thread_time() - c_in

    def _publish(self, t, q, x_d, force, now) -> bool:
        try:
            traced = t >= self._next_trace_t
            if traced:
                self._add_trace_point(q)
                self._next_trace_t = t + self.trace_period
            last = self.t_end is not None and t >= self.t_end - 1e-12
            if not (force or last or now >= self._next_wall):
                self._last = (t, np.array(q, dtype=float), None if x_d is None else np.array(x_d, dtype=float))
                return False
            if (last or force) and not traced:
                self._add_trace_point(q)  # the trace ends where the arm is
            if not (force or last) and self.viewer.pending > self.max_pending:
                self.skipped += 1  # the server is behind: show a later state instead
                self._last = (t, np.array(q, dtype=float), None if x_d is None else np.array(x_d, dtype=float))
                self._next_wall = now + self.min_interval
                return False
            self._last = None
            self._send(t, q, x_d, final=force or last)
            self._next_wall = self._clock() + self.min_interval
            return True
        except ViewerError as exc:
            self._drop(t, str(exc))
        except Exception as exc:  # noqa: BLE001 - a viewer bug must not stop a simulation either
            self._drop(t, f"{type(exc).__name__}: {exc}")
        return False

    def flush(self) -> bool:
        """Send the newest state offered (if it was skipped) and the trace, and wait until
        the server has taken every command. Returns False if the viewer is gone."""
        if self.failed is not None:
            return False
        if self._last is not None:
            t, q, x_d = self._last
            self.publish(t, q, x_d, force=True)
        try:
            self.viewer.pipeline(False)
        except ViewerError as exc:
            self._drop(float("nan"), str(exc))
        return self.failed is None

    # -- internals ------------------------------------------------------------------------
    def _add_trace_point(self, q) -> None:
        self._piece.append(self.viewer.ee_position(np.asarray(q, float)))
        self._piece_dirty = True

    def _send(self, t: float, q, x_d, final: bool = False) -> None:
        v = self.viewer
        q = np.asarray(q, dtype=float)
        v.display(q)
        v.set_overlay(t=float(t))
        if x_d is not None:
            v.set_target(np.asarray(x_d, float)[:3])
        if self.pose:
            v.set_frame("frame", v.frame_placement(q))
        if self._pose_traj:
            v.set_frame("target_frame", self.trajectory.sample(t)[0], opacity=0.45)
        new = len(self._piece) - self._piece_sent
        if self._piece_dirty and len(self._piece) >= 2 and (new >= self.trace_batch or final):
            v.set_trace_piece(self._piece_index, np.asarray(self._piece))
            self._piece_dirty = False
            self._piece_sent = len(self._piece)
            if len(self._piece) >= self.piece_points:  # freeze this piece, start the next at its end
                self._piece = [self._piece[-1]]
                self._piece_sent = 1
                self._piece_index += 1
        v.commit()
        self.frames += 1

    def _drop(self, t: float, why: str) -> None:
        self.failed = why
        warnings.warn(f"the viewer went away at t = {t:.4g} s ({why}); the simulation continues without it",
                      RuntimeWarning, stacklevel=3)


def path_points(trajectory, t0: float, t1: float, n: int = 400) -> np.ndarray:
    """Positions of a desired path at n times in [t0, t1]: (n, k), k = 2 or 3 (the
    translation of SE3 samples)."""
    pts = []
    for t in np.linspace(t0, t1, n):
        x = trajectory.sample(float(t))[0]
        pts.append(np.asarray(x.translation if hasattr(x, "translation") else x, dtype=float))
    return np.asarray(pts)
