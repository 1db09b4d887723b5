"""meshcat animations: replay of a saved run and self-motion, with play/pause.

A meshcat ``Animation`` is one clip per scene node, keyed by frame index at a
fixed frame rate; meshcat's "Animations" panel gives play, pause, reset, a time
scrubber and the speed (``timeScale``). The run is resampled at ``fps`` frames per
second of animation: frame k shows simulated time ``t0 + k·speed/fps``. Per frame:

* every visual geometry's placement (from ``pinocchio.updateGeometryPlacements``);
* the target sphere at x_d(t);
* the end-effector trace, as one piece per frame that becomes visible at that
  frame (a growing trace; meshcat cannot animate a line's vertices);
* the end-effector triad and, if the run recorded its desired rotation R_d, the
  desired frame's triad (pose tasks).

Only one animation exists per scene (meshcat's ``set_animation`` replaces it).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import ViewerError
from .meshcat_viewer import ROOT, MeshcatViewer

#: most trace pieces in one animation (pieces then span several frames)
MAX_TRACE_PIECES = 300


def resample(t: np.ndarray, values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Linear interpolation of samples ``values`` (N, ...) at ``t`` (N,) onto ``times`` (K,)."""
    v = np.asarray(values, float)
    flat = v.reshape(len(t), -1)
    out = np.column_stack([np.interp(times, t, flat[:, j]) for j in range(flat.shape[1])])
    return out.reshape((len(times),) + v.shape[1:])


def resample_rotations(t: np.ndarray, R: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Rotations R (N, 3, 3) sampled at ``t`` (N,), interpolated along the geodesic onto ``times`` (K,).

    Between t_j and t_{j+1}: R_j exp(α log(R_jᵀ R_{j+1})), α = (τ − t_j) / (t_{j+1} − t_j);
    outside [t_0, t_{N−1}] the end rotation.
    """
    R = np.asarray(R, float)
    out = np.empty((len(times), 3, 3))
    for k, tau in enumerate(times):
        j = int(np.clip(np.searchsorted(t, tau, side="right") - 1, 0, len(t) - 1))
        if j == len(t) - 1 or tau <= t[j]:
            out[k] = R[j]
            continue
        a = (tau - t[j]) / (t[j + 1] - t[j])
        out[k] = R[j] @ pin.exp3(a * pin.log3(R[j].T @ R[j + 1]))
    return out


def frame_times(t0: float, t1: float, fps: float, speed: float) -> np.ndarray:
    """Simulated times of the animation frames: t0 + k·speed/fps up to t1 (last frame at t1)."""
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a finite number > 0, got {fps}")
    if not (np.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be a finite number > 0 (1 = real time), got {speed}")
    dt = speed / fps
    k = int(np.floor((t1 - t0) / dt + 1e-9))
    times = t0 + dt * np.arange(k + 1)
    if times[-1] < t1 - 1e-9:
        times = np.append(times, t1)
    return times


def animate(viewer: MeshcatViewer, t: np.ndarray, q: np.ndarray, *, x_d: np.ndarray | None = None,
            path: np.ndarray | None = None, fps: float = 30.0, speed: float = 1.0, trace: bool = True,
            pose: bool = False, play: bool = True, repetitions: int = 1, frame_camera: bool = True,
            R_d: np.ndarray | None = None, title: str | None = None) -> int:
    """Load an animation of the arm along samples (t, q) into the viewer.

    Args:
        viewer: the viewer.
        t: (N,) sample times, s (increasing).   q: (N, n) joint positions.
        x_d: (N, k) desired end-effector positions (k = 2 or 3), drawn as the moving
            target; also the desired path when ``path`` is None.
        path: (M, k) the desired path to draw (default: x_d).
        fps: frames per second of animation.
        speed: simulated seconds per second of animation (1 = real time).
        trace: draw the growing end-effector trace.
        pose: draw the end-effector frame as a triad.
        R_d: (N, 3, 3) desired rotations (pose tasks): the desired frame is drawn as a
            second, paler triad at (x_d, R_d), which needs ``x_d`` (3-D).
        play: start playing at once.   repetitions: times to play (meshcat loops).
        frame_camera: point the camera at the arm over the whole motion.
        title: the run, for the page's overlay (robot, task, controller).

    Returns:
        The number of frames.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    if t.ndim != 1 or len(t) < 1 or q.shape != (len(t), viewer.model.nq):
        raise ViewerError(f"animate needs t (N,) and q (N, {viewer.model.nq}), got {t.shape} and {q.shape}")
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        raise ViewerError("animate needs increasing sample times t")
    if not np.isfinite(q).all():
        raise ViewerError("q has non-finite entries (a diverged run?): nothing to animate there")
    import meshcat.animation as ma

    times = frame_times(t[0], t[-1], fps, speed) if len(t) > 1 else t.copy()
    Q = resample(t, q, times) if len(t) > 1 else q.copy()
    Xd = None
    if x_d is not None:
        x_d = np.asarray(x_d, dtype=float)
        ok = np.isfinite(x_d).all(axis=1)
        if ok.any():
            Xd = viewer.to_world(resample(t[ok], x_d[ok], times) if ok.sum() > 1 else np.repeat(x_d[ok], len(times), 0))
    Rd = None
    if R_d is not None:
        R_d = np.asarray(R_d, dtype=float)
        if R_d.shape != (len(t), 3, 3) or Xd is None:
            raise ViewerError(f"animate needs R_d of shape ({len(t)}, 3, 3) with a 3-D x_d, got {R_d.shape}")
        okr = np.isfinite(R_d).all(axis=(1, 2))
        if okr.any():
            Rd = resample_rotations(t[okr], R_d[okr], times)
    draw_path = path if path is not None else (x_d[np.isfinite(x_d).all(axis=1)] if x_d is not None else None)
    draw_path = None if draw_path is None or len(draw_path) < 2 else viewer.to_world(draw_path)

    # trace: the end-effector positions at every sample (not only at frames)
    ee = np.array([viewer.ee_position(qi) for qi in q]) if trace else None
    if frame_camera:
        pick = np.linspace(0, len(Q) - 1, min(len(Q), 24)).round().astype(int)
        extra = [p for p in (draw_path, ee) if p is not None]
        viewer.frame_camera([Q[i] for i in pick], np.vstack(extra) if extra else None)
    if draw_path is not None:
        viewer.set_path(draw_path)

    anim = ma.Animation(default_framerate=fps)
    vis = viewer.vis
    for k, qk in enumerate(Q):
        with anim.at_frame(vis, k) as f:
            for node, T in zip(viewer.nodes, viewer.geometry_transforms(qk)):
                f[node].set_transform(T)
            if Xd is not None:
                T = np.eye(4)
                T[:3, 3] = Xd[k]
                f[f"{ROOT}/target"].set_transform(T)
            if pose:
                f[f"{ROOT}/frame"].set_transform(viewer.frame_placement(qk).homogeneous)
            if Rd is not None:
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = Rd[k], Xd[k]
                f[f"{ROOT}/target_frame"].set_transform(T)
    if Xd is not None:
        viewer.set_target(Xd[0])
    if pose:
        viewer.set_frame("frame", viewer.frame_placement(Q[0]))
    if Rd is not None:
        viewer.set_frame("target_frame", pin.SE3(Rd[0], Xd[0]), opacity=0.45)
    if trace and len(times) > 1:
        viewer.clear_trace()
        _trace_pieces(viewer, anim, t, ee, times)
    viewer.display(Q[0])
    overlay = {"t0": float(times[0]), "speed": float(speed), "t_end": float(times[-1])}
    if title is not None:
        overlay["title"] = title
    viewer.set_overlay(**overlay)
    vis.set_animation(anim, play=play, repetitions=int(repetitions))
    return len(times)


def _trace_pieces(viewer: MeshcatViewer, anim, t: np.ndarray, ee: np.ndarray, times: np.ndarray) -> None:
    """Piece j holds the trace between two frame times and becomes visible at the later one."""
    nf = len(times)
    per = max(1, int(np.ceil((nf - 1) / MAX_TRACE_PIECES)))
    bounds = list(range(0, nf - 1, per)) + [nf - 1]
    for j in range(len(bounds) - 1):
        k0, k1 = bounds[j], bounds[j + 1]
        t0, t1 = times[k0], times[k1]
        inside = (t > t0) & (t < t1)
        pts = np.vstack([_at(t, ee, t0), ee[inside], _at(t, ee, t1)])
        viewer.set_trace_piece(j, pts)
        node = viewer.vis[f"{ROOT}/trace/{j}"]
        with anim.at_frame(node, 0) as f:
            f.set_property("visible", "boolean", False)
        with anim.at_frame(node, k1) as f:
            f.set_property("visible", "boolean", True)
        if k1 < nf - 1:  # every clip lasts the whole animation, so that looping stays in step
            with anim.at_frame(node, nf - 1) as f:
                f.set_property("visible", "boolean", True)


def _at(t: np.ndarray, ee: np.ndarray, ti: float) -> np.ndarray:
    return np.array([np.interp(ti, t, ee[:, j]) for j in range(3)])[None, :]


def replay(viewer: MeshcatViewer, result, *, fps: float = 30.0, speed: float = 1.0, play: bool = True,
           pose: bool | None = None) -> int:
    """Animate a :class:`~rac.sim.SimulationResult` (its q, x_d and the end-effector trace).

    ``pose`` (draw the end-effector triad) defaults to True when the run's task error
    has 6 components (a pose task). A pose run that recorded its desired rotation
    (signal ``R_d``) also shows the desired frame, a paler triad at (x_d, R_d); a run
    saved without it shows the actual frame only. Returns the number of frames.
    """
    ok = np.isfinite(result.q).all(axis=1)
    if not ok.any():
        raise ViewerError("the run has no finite joint sample to show")
    n_ok = int(np.argmin(ok)) if not ok.all() else len(ok)  # stop at the first non-finite sample
    if pose is None:
        pose = result.e.ndim == 2 and result.e.shape[1] == 6
    x_d = result.x_d[:n_ok] if result.x_d.size else None
    R_d = result.signals.get("R_d")
    R_d = R_d[:n_ok] if pose and R_d is not None and x_d is not None and x_d.shape[1] == 3 else None
    return animate(viewer, result.t[:n_ok], result.q[:n_ok], x_d=x_d, fps=fps, speed=speed, play=play, pose=pose,
                   R_d=R_d, title=run_title(result, viewer.robot.name))


def run_title(result, robot: str) -> str:
    """The overlay's line for a run: robot, task (from the task error's size or the run's
    info), controller (from the run's info, when it was recorded)."""
    info = result.info or {}
    m = result.e.shape[1] if result.e.ndim == 2 else 0
    names = {"PlanarPosition": "planar position", "Position": "position", "Pose": "pose"}
    task = names.get(info.get("task"), info.get("task")) or \
        {2: "planar position", 3: "position", 6: "pose"}.get(m, f"{m}-D")
    parts = [str(info.get("robot") or robot), f"{task} task"]
    ctrl = info.get("controller")
    if ctrl:
        parts.append(str(ctrl))
    return " \u00b7 ".join(parts)


#: joint-space speed of a self-motion animation at speed 1 (rad/s, or m/s for prismatic joints)
SELF_MOTION_RATE = 0.5


def animate_self_motion(viewer: MeshcatViewer, path, x_fixed, *, fps: float = 30.0, speed: float = 1.0,
                        pose: bool = False, play: bool = True, repetitions: int = 1000) -> int:
    """Animate a self-motion (looping; a path that is not a loop is played there and back).

    ``path`` is a :class:`rac.analysis.zero_dynamics.SelfMotionPath` (e.g. from
    :func:`rac.viz.selfmotion.animation_path`) or any traced manifold given as a pair
    ``(s (K,), q (K, n))`` (closed when its ends coincide); the animation starts at s[0].
    ``x_fixed`` is the task value held (a position or an SE3), shown as the target sphere
    (and as a triad for a pose). Returns the frame count."""
    if isinstance(path, tuple):
        s, q = np.asarray(path[0], float), np.asarray(path[1], float)
        closed, stops = len(q) > 2 and np.allclose(q[0], q[-1], atol=1e-9), ("given",)
    else:
        s, q, closed = np.asarray(path.s, float), np.asarray(path.q, float), path.closed
        stops = tuple(path.stop_reasons.values())
    if len(s) < 2:
        raise ViewerError("the self-motion path has a single point: nothing to animate "
                          f"(it stopped at once: {', '.join(stops)})")
    if not closed:
        s = np.concatenate([s, 2 * s[-1] - s[-2::-1]])
        q = np.vstack([q, q[-2::-1]])
    t = (s - s[0]) / SELF_MOTION_RATE
    p = np.asarray(x_fixed.translation if hasattr(x_fixed, "translation") else x_fixed, float)
    n = animate(viewer, t, q, x_d=np.repeat(p[None, :], len(t), 0), path=None, fps=fps, speed=speed, trace=False,
                pose=pose, play=play, repetitions=repetitions)
    if hasattr(x_fixed, "rotation"):
        viewer.set_frame("target_frame", x_fixed, opacity=0.45)
    return n
