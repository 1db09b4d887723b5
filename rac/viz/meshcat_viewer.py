"""The arm and its task in meshcat: geometry, desired path, end-effector trace, target, camera.

:class:`MeshcatViewer` owns (or borrows) a :class:`~rac.viz.server.MeshcatServer`
and builds one scene under ``/meshcat/rac``:

* ``arm/<geometry>``: the URDF's visual geometry (meshes of example-robot-data
  robots, the boxes, cylinders and spheres of the RPR arm), loaded by Pinocchio's
  ``MeshcatVisualizer`` and placed from ``pinocchio.updateGeometryPlacements``;
* ``path``: the desired end-effector path, a thin tube (green);
* ``trace/<k>``: the actual end-effector trace, in pieces (magenta), so that a
  growing trace re-sends only its last piece;
* ``target``: x_d(t), a cyan dot and a ring around it facing the camera, both drawn
  over everything (x_d sits inside the end effector's body when the task is tracked:
  inside the RPR's load sphere, inside Panda's hand); ``frame`` and ``target_frame``:
  triads of the actual and desired end-effector frames (pose tasks); the desired one is
  longer, thinner and paler, so that it shows where it coincides with the actual one.

The page (:mod:`rac.viz.page`) has an overlay with the run, the time and a legend
(:meth:`MeshcatViewer.set_overlay`); the server replays the scene to a page that
connects late before the animation (:mod:`rac.viz._server_main`).

The camera frames the content: a top view for planar arms (all joint axes along
z), an oblique view for spatial ones. meshcat 0.3.2 keeps no camera *target*
(the orbit centre is the world origin), so the scene root is translated to put the
centre of the content at the origin, and the camera's
``position`` is written on ``/Cameras/default/rotated/<object>`` (three.js y-up
coordinates), which the server stores: exports and browsers that connect later
get the same view. meshcat's grid and axes would sit at the orbit centre: they are
hidden and rac draws its own floor grid (``grid``) under the arm.

Streaming (:mod:`rac.viz.stream`), animations (:mod:`rac.viz.animate`) and HTML
export build on this class. Every send has a timeout: a server that goes away
raises :class:`~rac.errors.ViewerDisconnectedError` instead of blocking.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pinocchio as pin

from ..errors import ViewerDisconnectedError, ViewerError
from ..robot import Robot, load_robot
from ..robot.registry import known_robot
from .server import MeshcatServer, require_meshcat
from .shapes import tube

ROOT = "rac"
PATH_COLOR = 0x2CA02C
TRACE_COLOR = 0xD6198C
TARGET_COLOR = 0x00C0FF  # cyan: none of the arms' colours (RPR: blue, orange, red; Panda: grey, black)
#: the triads' axis colours (x, y, z) and the desired frame's paler ones
FRAME_COLORS = (0xDD2222, 0x22AA22, 0x2255DD)
TARGET_FRAME_COLORS = (0xF29999, 0x99D699, 0x99B3F0)
#: the desired triad's length and width relative to the actual one's
TARGET_FRAME_SCALE, TARGET_FRAME_WIDTH = 1.45, 0.5
#: vertical field of view of meshcat's default camera, degrees
CAMERA_FOV = 75.0
#: warn when an exported HTML file is larger than this (bytes)
HTML_WARN_BYTES = 100_000_000



class _Window:
    """meshcat's ``ViewerWindow`` over a ZMQ DEALER socket, with timeouts and pipelining.

    meshcat's server answers every command with ``ok``. meshcat's own window waits for
    each answer (REQ); this one can also *pipeline*: commands are collected and
    :meth:`commit` sends them as one ``rac_batch`` message whose answer is collected
    later by :meth:`drain`, so a streaming simulation never waits for the server or the
    browsers. A server that has not answered the oldest message within ``timeout``
    seconds is declared gone.
    """

    def __init__(self, zmq_url: str, web_url: str, timeout: float):
        import zmq

        self.zmq_url, self.web_url = zmq_url, web_url
        self.timeout = float(timeout)
        self._zmq = zmq
        self._sent: list[float] = []  # send times of the commands not answered yet
        self.pipelined = False
        self._batch: list = []
        self.dead: str | None = None
        self._sock = zmq.Context.instance().socket(zmq.DEALER)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.setsockopt(zmq.SNDTIMEO, int(self.timeout * 1000))
        self._sock.connect(zmq_url)

    def set_timeout(self, seconds: float) -> None:
        self.timeout = float(seconds)
        if not self._sock.closed:
            self._sock.setsockopt(self._zmq.SNDTIMEO, int(self.timeout * 1000))

    @property
    def pending(self) -> int:
        """Commands sent and not answered yet."""
        return len(self._sent)

    def _fail(self, why: str):
        self.dead = why
        self._sock.close()
        return ViewerDisconnectedError(f"the meshcat server at {self.zmq_url} {why}")

    def _check(self) -> None:
        if self.dead:
            raise ViewerDisconnectedError(f"the meshcat server at {self.zmq_url} is gone ({self.dead})")

    def drain(self, block: bool = False) -> None:
        """Collect the answers that have arrived (all of them, waiting, if ``block``)."""
        import time

        self._check()
        zmq = self._zmq
        while self._sent:
            wait_ms = 0
            if block:
                wait_ms = max(1, int(1000 * (self._sent[0] + self.timeout - time.monotonic())))
            if not self._sock.poll(wait_ms, zmq.POLLIN):
                if time.monotonic() - self._sent[0] > self.timeout:
                    raise self._fail(f"did not answer within {self.timeout:g} s")
                if not block:
                    return
                continue
            self._sock.recv_multipart()
            self._sent.pop(0)

    def _send(self, frames: list[bytes]) -> None:
        import time

        self._check()
        try:
            self._sock.send_multipart([b""] + frames)
        except self._zmq.ZMQError as exc:
            raise self._fail(f"does not take commands ({exc})") from exc
        self._sent.append(time.monotonic())

    def send(self, command, wait: bool | None = None) -> None:
        """Send a meshcat command. Pipelined, it joins the batch that :meth:`commit` sends;
        otherwise it goes at once and, with ``wait`` (default), waits for the answer."""
        import umsgpack

        self._check()
        data = command.lower()
        if self.pipelined and wait is None:
            self._batch.append([data["type"], data["path"], umsgpack.packb(data)])
            return
        self._send([data["type"].encode("utf-8"), data["path"].encode("utf-8"), umsgpack.packb(data)])
        self.drain(block=True if wait is None else wait)

    def commit(self) -> None:
        """Send the batched commands in one message (rac's server understands ``rac_batch``)."""
        import umsgpack

        if self._batch:
            batch, self._batch = self._batch, []
            self._send([b"rac_batch", umsgpack.packb(batch)])
        self.drain()

    def get_scene_messages(self) -> list[bytes]:
        """The stored scene in the order a page applies it (rac's server's ``rac_scene``)."""
        import umsgpack

        self.commit()
        self.drain(block=True)
        self._send([b"rac_scene"])
        zmq = self._zmq
        if not self._sock.poll(int(1000 * max(self.timeout, 30.0)), zmq.POLLIN):
            raise self._fail("did not send its scene")
        self._sent.pop(0)
        return list(umsgpack.unpackb(self._sock.recv_multipart()[-1]))

    def get_scene(self) -> str:
        self.commit()
        self.drain(block=True)
        self._send([b"get_scene"])
        zmq = self._zmq
        if not self._sock.poll(int(1000 * max(self.timeout, 30.0)), zmq.POLLIN):
            raise self._fail("did not send its scene")
        self._sent.pop(0)
        return self._sock.recv_multipart()[-1].decode("utf-8")

    def close(self) -> None:
        if not self._sock.closed:
            self._sock.close()
        self.dead = self.dead or "closed"


def _hex(color: int) -> str:
    return f"#{int(color):06x}"


class _Overlay:
    """A ``rac_overlay`` command: fields for the page's overlay (kept by rac's server)."""

    def __init__(self, data: dict):
        self.data = data

    def lower(self) -> dict:
        return {"type": "rac_overlay", "path": "", "data": self.data}


def is_planar(robot: Robot, frame: str, samples: int = 3) -> bool:
    """True if the frame moves in the world x-y plane only (every joint a rotation about
    z or a translation in x-y), checked on the frame Jacobian at a few configurations."""
    model, data = robot.model, robot.data
    fid = robot.frame_id(frame)
    rng = np.random.default_rng(0)
    for _ in range(samples):
        q = robot.random_configuration(rng)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        if np.abs(J[[2, 3, 4]]).max() > 1e-9:
            return False
    return True


def _with_geometry(robot: Robot | str) -> Robot:
    if isinstance(robot, (str, bytes)) or hasattr(robot, "__fspath__"):
        return load_robot(robot, with_geometry=True)
    if robot.visual_model is not None:
        return robot
    if robot.source:
        # the same source with geometry; joints the robot lacks were locked (at neutral, as
        # load_robot does for names): lock them again and check that the kinematics agree
        full = load_robot(robot.source)
        missing = [j for j in full.joint_names if j not in robot.joint_names]
        other = load_robot(robot.source, with_geometry=True, locked_joints=missing) if missing else \
            load_robot(robot.source, with_geometry=True)
        same = other.joint_names == robot.joint_names and all(
            np.allclose(a.homogeneous, b.homogeneous) for a, b in zip(other.model.jointPlacements,
                                                                     robot.model.jointPlacements))
        if same:
            return Robot(model=robot.model, data=robot.model.createData(), name=robot.name, source=robot.source,
                         visual_model=other.visual_model, collision_model=None, urdf_path=robot.urdf_path,
                         unbounded_joints=robot.unbounded_joints)
    raise ViewerError(f"robot {robot.name!r} has no visual geometry: load it with "
                      "load_robot(..., with_geometry=True)")


class _OnTop:
    """A meshcat mesh drawn after the others (``renderOrder``); with a material without depth
    test it shows through whatever is in front of it."""

    def __new__(cls, geometry, material):
        import meshcat.geometry as mg

        class OnTop(mg.Mesh):
            def lower(self):
                data = super().lower()
                data["object"]["renderOrder"] = 10
                return data

        return OnTop(geometry, material)


def default_frame(robot: Robot) -> str:
    """The end-effector frame rac uses for a robot (the last frame of the model otherwise)."""
    known = known_robot(robot.name)
    name = known.frame if known is not None else None
    if name and robot.model.existFrame(name):
        return name
    return robot.model.frames[len(robot.model.frames) - 1].name


class MeshcatViewer:
    """A robot in a meshcat scene, with its task's path, trace and target.

    Args:
        robot: a :class:`~rac.robot.Robot` (with visual geometry, or loadable again from
            its ``source``) or anything :func:`~rac.robot.load_robot` accepts.
        frame: the end-effector frame (default: :func:`default_frame`).
        server: a running :class:`MeshcatServer` to use (not closed by this viewer);
            by default the viewer starts one on ``host`` and closes it in :meth:`close`.
        host: interface of the page when the viewer starts its server (default 127.0.0.1).
        port: port of the page when the viewer starts its server (default: a free one).
        planar: top view (default: detected with :func:`is_planar`).
        strict: a geometry that meshcat cannot load is a ViewerError (default: a warning).
        timeout: seconds to wait for the server on each command.

    Attributes:
        url: the page to open in a browser.
    """

    def __init__(self, robot: Robot | str, *, frame: str | None = None, server: MeshcatServer | None = None,
                 host: str = "127.0.0.1", port: int | None = None, planar: bool | None = None,
                 strict: bool = False, timeout: float = 10.0):
        require_meshcat()
        import meshcat

        self.robot = _with_geometry(robot)
        self.frame = frame or default_frame(self.robot)
        self.frame_id = self.robot.frame_id(self.frame)
        self.planar = is_planar(self.robot, self.frame) if planar is None else bool(planar)
        self._own_server = server is None
        self.server = MeshcatServer(host=host, web_port=port) if server is None else server
        self._window = _Window(self.server.zmq_url, self.server.web_url, timeout)
        self.vis = meshcat.Visualizer(window=self._window)
        self.url = self.server.web_url
        self.model = self.robot.model
        self.data = self.model.createData()
        self.vmodel = self.robot.visual_model
        self.vdata = self.vmodel.createData()
        self.center = np.zeros(3)
        self.radius = 1.0
        self._trace_pieces = 0
        self._has_target = False
        self._frames_shown: set[str] = set()
        self._grid_drawn = False
        self.camera_offset = np.array([0.0, 0.0, 1.0])
        self._legend: dict[str, list] = {}
        try:
            self._background()  # first: a page connected now shows rac's background at once
            self._load_arm(strict)
        except ViewerError:
            self.close()
            raise

    # -- construction ---------------------------------------------------------------------
    def _load_arm(self, strict: bool) -> None:
        with warnings.catch_warnings():  # meshcat 0.3.2 imports zmq.eventloop.ioloop (deprecated)
            warnings.simplefilter("ignore", DeprecationWarning)
            from pinocchio.visualize import MeshcatVisualizer

        viz = MeshcatVisualizer(self.model, None, self.vmodel)
        viz.viewer = self.vis
        viz.viewerVisualGroupName = f"{ROOT}/arm"
        self.nodes = []
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for g in self.vmodel.geometryObjects:
                viz.loadViewerGeometryObject(g, pin.GeometryType.VISUAL)
                self.nodes.append(f"{ROOT}/arm/{g.name}")
        problems = [str(w.message) for w in caught if issubclass(w.category, UserWarning)]
        if problems:
            msg = f"{self.robot.name}: meshcat could not load some geometry: " + "; ".join(problems)
            if strict:
                raise ViewerError(msg)
            warnings.warn(msg, stacklevel=3)
        self._shown: list = [None] * len(self.nodes)  # last transform sent per geometry
        self._scales = [np.diag(np.concatenate([np.asarray(g.meshScale, float).ravel(), [1.0]]))
                        for g in self.vmodel.geometryObjects]

    def _background(self) -> None:
        bg = self.vis["/Background"]
        bg.set_property("top_color", [0.97, 0.97, 0.97])
        bg.set_property("bottom_color", [0.78, 0.80, 0.84])

    # -- geometry -------------------------------------------------------------------------
    def geometry_transforms(self, q: np.ndarray) -> list[np.ndarray]:
        """World transforms (4, 4) of the visual geometries at q (mesh scale included)."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.vmodel, self.vdata)
        return [self.vdata.oMg[i].homogeneous @ S for i, S in enumerate(self._scales)]

    def frame_placement(self, q: np.ndarray) -> pin.SE3:
        """World placement of the end-effector frame at q."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return pin.SE3(self.data.oMf[self.frame_id])

    def ee_position(self, q: np.ndarray) -> np.ndarray:
        """World position (3,) of the end-effector frame at q, m."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array(self.data.oMf[self.frame_id].translation)

    def to_world(self, x, z: float | None = None) -> np.ndarray:
        """Task positions (k,) or (N, k) with k = 2 (planar) or 3 as world points (…, 3);
        planar ones at height ``z`` (default: the end-effector's height at neutral)."""
        x = np.asarray(x, dtype=float)
        if x.shape[-1] == 3:
            return x
        if x.shape[-1] != 2:
            raise ViewerError(f"task positions must have 2 or 3 coordinates, got shape {x.shape}")
        if z is None:
            z = float(self.ee_position(self.robot.neutral())[2])
        return np.concatenate([x, np.full(x.shape[:-1] + (1,), z)], axis=-1)

    def _arm_points(self, qs: Iterable[np.ndarray]) -> np.ndarray:
        pts = []
        boxes = []
        for g in self.vmodel.geometryObjects:
            geo = g.geometry
            try:
                geo.computeLocalAABB()
                lo, hi = np.array(geo.aabb_local.min_), np.array(geo.aabb_local.max_)
            except (AttributeError, RuntimeError):
                lo = hi = np.zeros(3)
            corners = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])])
            boxes.append(np.c_[corners, np.ones(8)].T)
        for q in qs:
            for T, C in zip(self.geometry_transforms(q), boxes):
                pts.append((T @ C)[:3].T)
        return np.concatenate(pts) if pts else np.zeros((1, 3))

    # -- camera ---------------------------------------------------------------------------
    def frame_camera(self, qs: Sequence[np.ndarray], points: np.ndarray | None = None, margin: float = 1.05) -> None:
        """Point the camera at the arm (at the configurations ``qs``) and ``points`` (N, 3).

        Sets :attr:`center` (the bounding box centre, m) and :attr:`radius` (m), moves the
        scene so that the centre is at the orbit centre, and places the camera: straight
        above for planar arms, from the front right and above otherwise, at the nearest
        distance from which every point is inside meshcat's 75° field of view (times
        ``margin``) on a square page.
        """
        P = self._arm_points(qs)
        if points is not None and len(points):
            P = np.vstack([P, np.asarray(points, float).reshape(-1, 3)])
        lo, hi = P.min(axis=0), P.max(axis=0)
        self.center = 0.5 * (lo + hi)
        half = 0.5 * (hi - lo)
        if self.planar:
            self.radius = float(max(np.hypot(half[0], half[1]), 0.05))
            direction = np.array([0.0, -1e-3, 1.0])  # above, a hair to the south: +y is up on screen
        else:
            self.radius = float(max(np.linalg.norm(half), 0.05))
            direction = np.array([1.0, 0.55, 0.45])  # front right, above
        direction /= np.linalg.norm(direction)
        # the nearest camera distance d along `direction` from which every point is inside the
        # view (a square page; wider pages only add room): |p.u|, |p.r| <= tan(fov/2) (d - p.w)
        f = -direction
        r = np.cross(f, [0.0, 0.0, 1.0])
        r /= np.linalg.norm(r)
        u = np.cross(r, f)
        rel = P - self.center
        th = np.tan(np.radians(CAMERA_FOV / 2))
        need = margin * np.maximum(np.abs(rel @ u), np.abs(rel @ r)) / th - rel @ f
        d = float(max(need.max(), 0.1))
        offset = d * direction
        shift = np.eye(4)
        shift[:3, 3] = -self.center
        self.vis[ROOT].set_transform(shift)
        self._grid(lo, hi)
        # meshcat's camera lives in a y-up frame: (x, y, z) world -> (x, z, -y)
        self.vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(offset[0]), float(offset[2]), float(-offset[1])])
        self.camera_offset = offset

    def _grid(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """A floor grid under the content (meshcat's own grid and axes sit at the orbit
        centre, which is no longer the world origin: they are hidden)."""
        import meshcat.geometry as mg

        if not self._grid_drawn:
            self.vis["/Grid"].set_property("visible", False)
            self.vis["/Axes"].set_property("visible", False)
            self._grid_drawn = True
        span = max(hi[0] - lo[0], hi[1] - lo[1], 0.1)
        step = 10 ** np.floor(np.log10(span / 2))
        step = step * 5 if span / step > 20 else step
        half = 1.5 * span
        z = min(0.0, lo[2]) - 1e-3
        def ticks(c: float) -> np.ndarray:
            return np.arange(np.floor((c - half) / step), np.ceil((c + half) / step) + 1) * step

        ticks_x, ticks_y = ticks(self.center[0]), ticks(self.center[1])
        x0, x1, y0, y1 = ticks_x[0], ticks_x[-1], ticks_y[0], ticks_y[-1]
        seg = [[(x, y0, z), (x, y1, z)] for x in ticks_x] + [[(x0, y, z), (x1, y, z)] for y in ticks_y]
        P = np.asarray(seg, dtype=np.float32).reshape(-1, 3).T
        self.vis[f"{ROOT}/grid"].set_object(mg.LineSegments(mg.PointsGeometry(P), mg.LineBasicMaterial(color=0xB4B4B4)))
        self.grid_step = float(step)

    def pixel_of(self, point, width: int, height: int) -> tuple[float, float]:
        """Where the camera set by :meth:`frame_camera` shows a world point (3,): pixel
        (column, row) from the top left of a ``width`` × ``height`` page (meshcat's
        perspective camera: vertical field of view 75°, looking at the orbit centre,
        world z up on screen)."""
        C = self.camera_offset
        f = -C / np.linalg.norm(C)
        r = np.cross(f, [0.0, 0.0, 1.0])
        r /= np.linalg.norm(r)
        u = np.cross(r, f)
        p = np.asarray(point, float) - self.center - C
        depth = p @ f
        if depth <= 0:
            raise ViewerError(f"{point} is behind the camera")
        th = np.tan(np.radians(CAMERA_FOV / 2))
        xn = (p @ r) / depth / (th * width / height)
        yn = (p @ u) / depth / th
        return (xn + 1) / 2 * width, (1 - yn) / 2 * height

    # -- content --------------------------------------------------------------------------
    def display(self, q: np.ndarray) -> None:
        """Show the arm at q (n,) (only the geometries that moved are sent)."""
        for k, (node, T) in enumerate(zip(self.nodes, self.geometry_transforms(np.asarray(q, float)))):
            if self._shown[k] is None or not np.array_equal(self._shown[k], T):
                self.vis[node].set_transform(T)
                self._shown[k] = T

    def _tube_object(self, points: np.ndarray, radius: float, color: int, opacity: float = 1.0):
        import meshcat.geometry as mg

        V, F = tube(points, radius)
        if len(F) == 0:
            return None
        mat = mg.MeshLambertMaterial(color=color, opacity=opacity, transparent=opacity < 1.0)
        return mg.Mesh(mg.TriangularMeshGeometry(V, F), mat)

    def set_path(self, points, radius: float | None = None) -> None:
        """Draw the desired end-effector path: world points (N, 3), or task positions (N, 2)."""
        P = self.to_world(points)
        obj = self._tube_object(P, radius or 0.6 * self.tube_radius, PATH_COLOR, 0.8)
        if obj is not None:
            self.vis[f"{ROOT}/path"].set_object(obj)
            self._add_legend("path", "desired path", PATH_COLOR)

    @property
    def tube_radius(self) -> float:
        """Radius of the path and trace tubes, m (scaled with the scene)."""
        return float(np.clip(0.004 * self.radius, 0.002, 0.01))

    def set_trace_piece(self, k: int, points) -> None:
        """Draw piece ``k`` of the actual end-effector trace (world points (N, 3))."""
        obj = self._tube_object(self.to_world(points), self.tube_radius, TRACE_COLOR)
        if obj is not None:
            self.vis[f"{ROOT}/trace/{k}"].set_object(obj)
            self._trace_pieces = max(self._trace_pieces, k + 1)
            self._add_legend("trace", "end-effector trace", TRACE_COLOR)

    def clear_trace(self) -> None:
        """Delete the trace."""
        self.vis[f"{ROOT}/trace"].delete()
        self._trace_pieces = 0

    @property
    def target_radius(self) -> float:
        """Radius of the target's dot, m (its ring is :attr:`target_ring_radius`)."""
        return float(np.clip(0.012 * self.radius, 0.006, 0.03))

    @property
    def target_ring_radius(self) -> float:
        """Radius of the ring around the target, m: outside the end effector's body (the
        visual geometries whose bounding box holds the end-effector point, e.g. the RPR's
        load sphere), at least three times the dot's."""
        return float(max(3.0 * self.target_radius, 1.1 * self._ee_body_size()))

    def _ee_body_size(self, q: np.ndarray | None = None) -> float:
        """Largest distance from the end-effector point to the far side of a visual geometry's
        bounding box that holds the point (0 if none), m."""
        q = self.robot.neutral() if q is None else q
        p = self.ee_position(q)
        size = 0.0
        for g, T in zip(self.vmodel.geometryObjects, self.geometry_transforms(q)):
            try:
                g.geometry.computeLocalAABB()
                lo, hi = np.array(g.geometry.aabb_local.min_), np.array(g.geometry.aabb_local.max_)
            except (AttributeError, RuntimeError):
                continue
            local = np.linalg.solve(T, np.r_[p, 1.0])[:3]  # the point in the geometry's (scaled) frame
            if np.all(local >= lo - 1e-9) and np.all(local <= hi + 1e-9):
                c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
                S = T[:3, :3]
                size = max(size, float(np.linalg.norm(S @ (c - local)) + np.abs(S @ h).max()))
        return size

    def set_target(self, x) -> None:
        """Put the target (x_d: task position (2,) or world point (3,)) there: an unlit
        cyan dot and a ring facing the camera, drawn over everything else."""
        import meshcat.geometry as mg

        if not self._has_target:
            mat = mg.MeshBasicMaterial(color=TARGET_COLOR, depthTest=False, depthWrite=False)
            self.vis[f"{ROOT}/target/dot"].set_object(_OnTop(mg.Sphere(self.target_radius), mat))
            # the ring: a circle in the plane normal to the viewing direction
            f = self.camera_offset / np.linalg.norm(self.camera_offset)
            a = np.cross(f, [1.0, 0.0, 0.0] if abs(f[0]) < 0.9 else [0.0, 1.0, 0.0])
            a /= np.linalg.norm(a)
            b = np.cross(f, a)
            s = np.linspace(0, 2 * np.pi, 49)
            ring = self.target_ring_radius * (np.outer(np.cos(s), a) + np.outer(np.sin(s), b))
            V, F = tube(ring, 0.25 * self.target_radius, sides=6)
            mat = mg.MeshBasicMaterial(color=TARGET_COLOR, depthTest=False, depthWrite=False)
            self.vis[f"{ROOT}/target/ring"].set_object(_OnTop(mg.TriangularMeshGeometry(V, F), mat))
            self._has_target = True
            self._add_legend("target", "target x_d (ring, drawn on top)", TARGET_COLOR, ring=True)
        T = np.eye(4)
        T[:3, 3] = self.to_world(x)
        self.vis[f"{ROOT}/target"].set_transform(T)

    def set_frame(self, name: str, placement: pin.SE3 | np.ndarray, opacity: float = 1.0) -> None:
        """Draw (once) and place a triad ``name`` (``"frame"``: actual, ``"target_frame"``:
        desired) at a placement (SE3 or (4, 4)); x red, y green, z blue."""
        import meshcat.geometry as mg

        node = f"{ROOT}/{name}"
        if name not in self._frames_shown:
            L = float(np.clip(0.12 * self.radius, 0.05, 0.2))
            w = L / 12
            colors = FRAME_COLORS
            if name == "target_frame":  # longer, thinner, paler: visible where it coincides with "frame"
                L, w, colors = TARGET_FRAME_SCALE * L, TARGET_FRAME_WIDTH * w, TARGET_FRAME_COLORS
            for axis, color in enumerate(colors):
                size = [w, w, w]
                size[axis] = L
                T = np.eye(4)
                T[axis, 3] = L / 2
                self.vis[f"{node}/{'xyz'[axis]}"].set_object(
                    mg.Box(size), mg.MeshLambertMaterial(color=color, opacity=opacity, transparent=opacity < 1))
                self.vis[f"{node}/{'xyz'[axis]}"].set_transform(T)
            self._frames_shown.add(name)
            if name == "target_frame":
                self._add_legend(name, "desired frame (long, pale triad)", TARGET_FRAME_COLORS[0])
            elif name == "frame":
                self._add_legend(name, "end-effector frame (x red, y green, z blue)", FRAME_COLORS[0])
        M = placement.homogeneous if isinstance(placement, pin.SE3) else np.asarray(placement, float)
        self.vis[node].set_transform(M)

    # -- overlay --------------------------------------------------------------------------
    def set_overlay(self, **fields) -> None:
        """Update the page's overlay: ``title`` (the run: robot, task, controller), ``info``
        (a second line), ``t`` (the time of a live frame, s), ``t0`` and ``speed`` (a
        replay's time = t0 + speed × animation time), ``t_end`` (s), ``legend``
        (``[[label, css colour, ring?], ...]``; rac fills it as it draws). The server keeps
        the newest value of each field for pages that connect later and for exports."""
        data = {k: (float(v) if isinstance(v, (np.floating, np.integer)) else v) for k, v in fields.items()}
        self._window.send(_Overlay(data))

    def _add_legend(self, key: str, label: str, color: int, ring: bool = False) -> None:
        if key in self._legend:
            return
        self._legend[key] = [label, _hex(color)] + ([True] if ring else [])
        order = ("path", "trace", "target", "frame", "target_frame")
        self.set_overlay(legend=[self._legend[k] for k in order if k in self._legend])

    # -- export ---------------------------------------------------------------------------
    def static_html(self, autoplay: bool = True) -> str:
        """The scene as one self-contained HTML page (meshcat's viewer JavaScript inlined).

        The page loads the scene first (background, camera, geometry, path, overlay) and
        the animation last, paused; once it has drawn the scene it plays (``autoplay``)
        or waits for a click on "play" (:mod:`rac.viz.page`). A ``#t=SECONDS`` suffix on
        the page's URL pauses the animation at that time of the animation (simulated time
        divided by the replay speed), for stills.
        """
        from .page import export_page

        return export_page(self._window.get_scene_messages(), autoplay=autoplay)

    def save_html(self, path, autoplay: bool = True) -> Path:
        """Write :meth:`static_html` to ``path``; warns when the file is very large."""
        path = Path(path)
        html = self.static_html(autoplay=autoplay)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(html, encoding="utf-8")
        size = path.stat().st_size
        if size > HTML_WARN_BYTES:
            warnings.warn(f"{path} is {size / 1e6:.0f} MB: browsers may fail to open it; "
                          "export fewer frames (lower fps) or a shorter run", stacklevel=2)
        return path

    # -- lifetime -------------------------------------------------------------------------
    def set_timeout(self, seconds: float) -> None:
        """Seconds to wait for the server on each later command."""
        if not (np.isfinite(seconds) and seconds > 0):
            raise ValueError(f"timeout must be a finite number > 0 (s), got {seconds}")
        self._window.set_timeout(seconds)

    def pipeline(self, on: bool) -> None:
        """Pipelined sending (for streaming): commands are batched until :meth:`commit`,
        which does not wait for the server's answer; :attr:`pending` counts the batches in
        flight. Turning it off sends the batch and waits for every answer."""
        try:
            if not on and self.connected:
                self._window.commit()
                self._window.drain(block=True)
        finally:
            self._window.pipelined = bool(on)

    def commit(self) -> None:
        """Send the commands batched since the last commit (pipelined mode), without waiting."""
        self._window.commit()

    @property
    def pending(self) -> int:
        """Commands sent and not yet answered by the server (see :meth:`pipeline`)."""
        self._window.drain()
        return self._window.pending

    @property
    def connected(self) -> bool:
        """False once a command timed out or the viewer was closed."""
        return self._window.dead is None

    def close(self) -> None:
        """Close the connection and, if this viewer started it, the server."""
        self._window.close()
        if self._own_server:
            self.server.close()

    def __enter__(self) -> "MeshcatViewer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"MeshcatViewer({self.robot.name}, frame {self.frame!r}, {self.url})"
