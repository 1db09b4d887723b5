"""The meshcat viewer without a browser: geometry, camera, self-motion, streaming, run files, CLI.

Every test that starts a meshcat server closes it (the ``viewer`` fixture, context managers).
"""

import sys
import warnings

import numpy as np
import pinocchio as pin
import pytest

from rac.cli import main
from rac.errors import (
    RacError,
    RunFileError,
    RunFileNotFoundError,
    ViewerDisconnectedError,
    ViewerError,
    ViewerUnavailableError,
)
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.robot import load_robot
from rac.robot.rpr import Q0_PAPER, from_paper
from rac.sim import simulate
from rac.task.tasks import PlanarPosition, Pose, Position
from rac.viz.animate import frame_times, resample
from rac.viz.meshcat_viewer import MeshcatViewer, is_planar
from rac.viz.runfile import load_run, robot_for_run
from rac.viz.selfmotion import animation_path
from rac.viz.server import MeshcatServer
from rac.viz.shapes import tube
from rac.viz.stream import LivePublisher, path_points

pytestmark = pytest.mark.filterwarnings("ignore:zmq.eventloop.ioloop is deprecated:DeprecationWarning")

Q0 = from_paper(np.asarray(Q0_PAPER))
PANDA_READY = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])


@pytest.fixture
def viewer():
    with MeshcatViewer("rpr", strict=True) as v:
        yield v


# -- shapes -----------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["circle", "helix"])
def test_tube_vertices_lie_on_the_tube(kind):
    """Every vertex is at the radius from its polyline point, in the plane normal to the tangent."""
    s = np.linspace(0, 2 * np.pi, 40)
    P = np.c_[np.cos(s), np.sin(s), 0 * s] if kind == "circle" else np.c_[np.cos(s), np.sin(s), 0.5 * s]
    if kind == "helix":
        P = np.c_[0.1 * s, 0 * s, 0 * s] + 0.01 * np.c_[np.cos(5 * s), np.sin(5 * s), 0 * s]  # not planar
    V, F = tube(P, 0.01, sides=6)
    assert V.shape == (40 * 6, 3) and F.shape == (2 * 39 * 6, 3)
    assert F.max() == len(V) - 1
    Vk = V.reshape(40, 6, 3).astype(float)
    d = np.linalg.norm(Vk - P[:, None, :], axis=2)
    np.testing.assert_allclose(d, 0.01, rtol=1e-5)
    T = np.gradient(P, axis=0)
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    assert np.abs(np.einsum("kij,kj->ki", Vk - P[:, None, :], T)).max() < 1e-6


def test_tube_of_a_point_is_empty():
    V, F = tube(np.zeros((3, 3)), 0.01)
    assert V.shape == (0, 3) and F.shape == (0, 3)


# -- robots and camera ------------------------------------------------------------------------
def test_planar_detection(rpr, panda):
    assert is_planar(load_robot("rpr"), "ee")
    assert not is_planar(panda, "panda_hand_tcp")


def test_geometry_is_the_urdf_visuals(viewer):
    """One node per URDF visual; its transform is Pinocchio's placement (and the load sphere's
    centre is 0.6 m along link 2 from the phi2 joint, as the URDF says)."""
    from rac.robot.loading import builtin_urdf

    assert len(viewer.nodes) == builtin_urdf("rpr").read_text().count("<visual>") == 5
    Ts = viewer.geometry_transforms(Q0)
    names = [g.name for g in viewer.vmodel.geometryObjects]
    load = Ts[[i for i, n in enumerate(names) if n.startswith("load")][0]]
    ee = viewer.ee_position(Q0)
    np.testing.assert_allclose(load[:3, 3], ee + [0, 0, 0.03], atol=1e-12)
    phi1, r1, phi2 = Q0
    np.testing.assert_allclose(ee[:2], [r1 * np.cos(phi1) + 0.6 * np.cos(phi1 + phi2),
                                        r1 * np.sin(phi1) + 0.6 * np.sin(phi1 + phi2)], atol=1e-12)


def _content_fits(v: MeshcatViewer, P: np.ndarray, aspect: float = 4 / 3) -> bool:
    for p in P:
        x, y = v.pixel_of(p, int(480 * aspect), 480)
        if not (0 <= x <= 480 * aspect and 0 <= y <= 480):
            return False
    return True


def test_top_view_frames_the_rpr_arm(viewer):
    """Planar arm: camera straight above the content's centre; every point of the arm and the
    path projects inside a 4:3 page, and the content fills more than half its height or width."""
    path = viewer.to_world(path_points(PaperConfig().circle(), 0, 5))
    viewer.frame_camera([Q0], path)
    off = viewer.camera_offset
    assert np.degrees(np.arctan2(np.hypot(off[0], off[1]), off[2])) < 0.1  # top view
    P = np.vstack([viewer._arm_points([Q0]), path])
    assert _content_fits(viewer, P)
    px = np.array([viewer.pixel_of(p, 640, 480) for p in P])
    span = px.max(axis=0) - px.min(axis=0)
    assert span[0] > 320 or span[1] > 240
    # +y of the world is up on the screen, +x to the right
    a, b = viewer.pixel_of(viewer.center + [0, 0.1, 0], 640, 480), viewer.pixel_of(viewer.center, 640, 480)
    assert a[1] < b[1] and abs(a[0] - b[0]) < 1
    c = viewer.pixel_of(viewer.center + [0.1, 0, 0], 640, 480)
    assert c[0] > b[0]


def test_oblique_view_frames_panda(panda):
    with MeshcatViewer(load_robot("panda", with_geometry=True, locked_joints=["panda_finger_joint1",
                                                                               "panda_finger_joint2"]),
                       strict=True) as v:
        assert v.frame == "panda_hand_tcp" and not v.planar
        v.frame_camera([PANDA_READY])
        off = v.camera_offset
        elevation = np.degrees(np.arctan2(off[2], np.hypot(off[0], off[1])))
        assert 10 < elevation < 60
        assert _content_fits(v, v._arm_points([PANDA_READY]))
        assert len(v.nodes) == len(v.vmodel.geometryObjects) >= 10  # meshes, all loaded (strict)


def test_robot_without_geometry_is_reloaded_with_it(rpr, panda):
    """A Robot loaded without geometry (as rac simulate does, with locked fingers) still shows."""
    with MeshcatViewer(panda) as v:
        assert v.robot.model is panda.model and v.robot.visual_model is not None
        assert v.model.nq == 7


# -- self-motion ------------------------------------------------------------------------------
def test_rpr_self_motion_keeps_the_end_effector_fixed():
    robot = load_robot("rpr")
    task = PlanarPosition(robot, "ee")
    x0 = task.value(Q0)
    path = animation_path(task, Q0, ds=0.01)
    ee = np.array([task.value(q) for q in path.q])
    assert np.abs(ee - x0).max() < 1e-9
    # a real motion: phi1 sweeps more than a radian, r1 goes to its upper limit 1 m at both ends
    assert np.ptp(path.q[:, 0]) > 1.0
    assert not path.closed
    assert all(r.startswith("joint limit") for r in path.stop_reasons.values())
    assert path.q[[0, -1], 1].min() > 1.0 - 0.02
    # each step is along ker J (first order): J dq = O(h^2)
    for k in range(0, len(path.q) - 1, 25):
        J = task.evaluate(path.q[k], np.zeros(3)).J
        dq = path.q[k + 1] - path.q[k]
        assert np.linalg.norm(J @ dq) < 5e-3 * np.linalg.norm(dq)
    np.testing.assert_allclose(np.diff(path.s), 0.01, rtol=0.05)


def test_panda_self_motion_pose_fixed_and_chosen_direction(panda):
    pose = Pose(panda, "panda_hand_tcp")
    M0 = pose.value(PANDA_READY)
    path = animation_path(pose, PANDA_READY, ds=0.02)
    for q in path.q[::10]:
        M = pose.value(q)
        assert np.linalg.norm(M.translation - M0.translation) < 1e-9
        assert np.linalg.norm(pin.log3(M.rotation @ M0.rotation.T)) < 1e-9
    assert np.ptp(path.q[:, 0]) > 1.0  # the elbow swings: joint 1 moves more than a radian
    # r = 4 for the position task: the path starts along the direction chosen (joint 7 alone)
    task = Position(panda, "panda_hand_tcp")
    d = np.eye(7)[6]
    path = animation_path(task, PANDA_READY, ds=0.02, direction=d)
    k0 = int(np.argmin(np.linalg.norm(path.q - PANDA_READY, axis=1)))
    step = path.q[k0 + 1] - path.q[k0]
    assert step @ d / np.linalg.norm(step) > 0.99  # joint 7 only moves the hand's orientation
    assert max(np.linalg.norm(task.value(q) - task.value(PANDA_READY)) for q in path.q) < 1e-9


def test_self_motion_bad_input(rpr):
    task = PlanarPosition(load_robot("rpr"), "ee")
    with pytest.raises(RacError, match="outside the joint limits: r1 = 1.5") as exc:
        animation_path(task, [0.0, 1.5, 0.0])
    assert isinstance(exc.value, ValueError)
    with pytest.raises(RacError, match="ds"):
        animation_path(task, Q0, ds=0.0)
    with pytest.raises(RacError, match=r"direction .* shape \(3,\)"):
        animation_path(task, Q0, direction=[1.0, 0.0])


# -- animation sampling -----------------------------------------------------------------------
def test_frame_times_and_resampling():
    t = frame_times(0.0, 1.0, fps=30, speed=0.5)
    np.testing.assert_allclose(np.diff(t), 0.5 / 30)
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.0)
    ts = np.linspace(0, 1, 11)
    np.testing.assert_allclose(resample(ts, np.c_[ts, 2 * ts], np.array([0.25, 0.5])), [[0.25, 0.5], [0.5, 1.0]])
    with pytest.raises(ValueError, match="speed"):
        frame_times(0, 1, 30, 0)


def test_rotation_resampling_follows_the_geodesic():
    from rac.viz.animate import resample_rotations

    w = np.array([0.3, -0.2, 0.9])
    R0 = pin.utils.rpyToMatrix(0.1, 0.2, 0.3)
    Rs = np.array([pin.exp3(k * w) @ R0 for k in range(3)])  # a constant-rate turn about one axis
    out = resample_rotations(np.array([0.0, 1.0, 2.0]), Rs, np.array([-1.0, 0.25, 1.5, 2.0, 3.0]))
    for R, a in zip(out, (0.0, 0.25, 1.5, 2.0, 2.0)):
        np.testing.assert_allclose(R, pin.exp3(a * w) @ R0, atol=1e-12)


# -- streaming --------------------------------------------------------------------------------
class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_publisher_is_throttled_to_the_display_rate(viewer):
    """1000 samples offered over 1 s of (fake) wall-clock time at 30 fps: ~30 frames, the last
    sample always; the trace ends at the last arm position."""
    clock = _Clock()
    # the fake clock runs faster than the server: never skip for it here
    pub = LivePublisher(viewer, fps=30, t_end=0.999, clock=clock, max_pending=10**6)
    for k in range(1000):
        clock.t = k * 1e-3
        pub.publish(k * 1e-3, Q0, x_d=[0.8, 0.2])
    assert pub.flush()
    assert 29 <= pub.frames <= 32 and pub.skipped == 0
    assert pub.failed is None and viewer.pending == 0
    np.testing.assert_allclose(pub._piece[-1], viewer.ee_position(Q0))
    # with a server allowed no backlog, due frames are skipped instead, never more sent
    pub = LivePublisher(viewer, fps=30, t_end=0.999, clock=clock, max_pending=0)
    for k in range(1000):
        clock.t = 1.0 + k * 1e-3
        pub.publish(k * 1e-3, Q0, x_d=[0.8, 0.2])
    assert pub.flush()
    assert 29 <= pub.frames + pub.skipped <= 32 and pub.frames >= 1


def test_viewer_going_away_does_not_stop_the_simulation(viewer):
    """The server is killed mid-run: the run completes, identical to a run without viewer."""
    cfg = PaperConfig(duration=0.3)
    ctrl, plant, q0 = build_adaptive(cfg)
    ref = simulate(ctrl, plant, q0, duration=0.3)
    pub = LivePublisher(viewer, fps=1e6, t_end=0.3, timeout=0.5, max_pending=10**6)  # every sample a frame

    def on_sample(t, sample):
        if sample.index == 100:
            viewer.server.close()
        pub(t, sample)

    with pytest.warns(RuntimeWarning, match="viewer went away"):
        res = simulate(ctrl, plant, q0, duration=0.3, on_sample=on_sample)
        # commands are pipelined: a dead server shows when its answers are overdue (timeout)
        assert not pub.flush()
    assert pub.failed is not None and pub.frames >= 100
    np.testing.assert_array_equal(res.q, ref.q)
    assert not viewer.connected
    with pytest.raises(ViewerDisconnectedError):
        viewer.display(q0)


def test_server_is_stopped_and_listens_on_loopback():
    with MeshcatServer() as srv:
        assert srv.web_url.startswith("http://127.0.0.1:") and srv.zmq_url.startswith("tcp://127.0.0.1:")
        assert srv.running
        pid = srv.pid
    assert not srv.running
    import os

    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


# -- run files --------------------------------------------------------------------------------
def _short_run(tmp_path, duration=0.2):
    cfg = PaperConfig(duration=duration)
    ctrl, plant, q0 = build_adaptive(cfg)
    res = simulate(ctrl, plant, q0, duration=duration)
    return res, res.save(tmp_path / "run.npz")


def test_run_file_errors_name_the_file(tmp_path):
    missing = tmp_path / "nope.npz"
    with pytest.raises(RunFileNotFoundError, match="nope.npz"):
        load_run(missing)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"this is not a zip file at all")
    with pytest.raises(RunFileError, match="bad.npz"):
        load_run(bad)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.zeros(3))
    with pytest.raises(RunFileError, match="foreign.npz.* not a "):
        load_run(foreign)
    res, path = _short_run(tmp_path)
    assert robot_for_run(load_run(path), path).name == "rpr"
    with pytest.raises(RunFileError, match="another robot"):
        robot_for_run(load_run(path), path, "panda")
    assert issubclass(RunFileError, RacError)


def test_cli_reports_a_bad_run_file_in_one_line(tmp_path, capsys):
    assert main(["view", str(tmp_path / "missing.npz"), "--html", str(tmp_path / "x.html")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "missing.npz" in err and "not found" in err


def test_cli_without_the_viewer_extra_says_how_to_install(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "meshcat", None)  # import meshcat now fails
    assert main(["view", "--self-motion", "--html", str(tmp_path / "x.html")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "pip install 'rac[viewer]'" in err
    with pytest.raises(ViewerUnavailableError):
        MeshcatViewer("rpr")


def test_replay_export_contains_the_animation(tmp_path, capsys):
    """rac view RUN.npz --html: one offline file with meshcat's JavaScript, the arm and an
    animation with one frame per 1/30 s of the run."""
    res, path = _short_run(tmp_path, 0.5)
    html = tmp_path / "replay.html"
    assert main(["view", str(path), "--html", str(html)]) == 0
    out = capsys.readouterr().out
    assert "16 frames" in out  # 0.5 s at 30 fps: frames at 0, 1/30, ..., 15/30 = 0.5
    text = html.read_text()
    assert "MeshCat.Viewer" in text and "http://" not in text.split("<script>", 1)[0]
    msgs = _export_messages(text)
    types = [m["type"] for m in msgs]
    assert types.count("set_animation") == 1 and types[-1] == "set_animation"  # the animation last
    assert types.index("rac_scene_end") == len(types) - 2
    assert types.count("set_object") > 5
    clips = {c["path"]: c["clip"] for c in msgs[-1]["animations"]}
    arm = next(p for p in clips if "/arm/" in p)
    assert max(len(tr["keys"]) for tr in clips[arm]["tracks"]) == 16
    overlay = {k: v for m in msgs if m["type"] == "rac_overlay" for k, v in m["data"].items()}
    assert overlay["t0"] == 0.0 and overlay["speed"] == 1.0 and abs(overlay["t_end"] - 0.5) < 1e-12
    assert overlay["title"] == "rpr \u00b7 planar position task \u00b7 AdaptiveController"  # from the run's info
    assert [x[0] for x in overlay["legend"]][:3] == ["desired path", "end-effector trace",
                                                      "target x_d (ring, drawn on top)"]
    assert "about" in out and "s, paused, then plays" in out  # the expected load time


def _export_messages(text: str) -> list:
    """The scene messages embedded in an exported page, decoded, in the order the page applies them."""
    import base64
    import json
    import re

    import umsgpack

    data = re.search(r'<script id="rac-scene" type="application/json">(.*?)</script>', text, re.S).group(1)
    return [umsgpack.unpackb(base64.b64decode(m)) for m in json.loads(data)]


def _served_messages(port: int, until: str = "rac_scene_end", stop=None) -> list:
    """Connect to a server's websocket as a page does; the decoded messages up to the first of type
    ``until``, or, with ``stop``, up to the first message m after that for which stop(m) is true."""
    import asyncio

    import tornado.websocket
    import umsgpack

    async def grab():
        ws = await tornado.websocket.websocket_connect(f"ws://127.0.0.1:{port}/")
        msgs, seen = [], False
        try:
            while True:
                raw = await asyncio.wait_for(ws.read_message(), 60)
                assert raw is not None, "the server closed the websocket"
                msgs.append(umsgpack.unpackb(raw))
                if seen and stop(msgs[-1]):
                    break
                if msgs[-1]["type"] == until:
                    if stop is None:
                        break
                    seen = True
        finally:
            ws.close()
        return msgs

    return asyncio.run(grab())


def _first(msgs, pred) -> int:
    return next(i for i, m in enumerate(msgs) if pred(m))


def test_a_page_that_connects_late_gets_the_scene_first(tmp_path):
    """A page connecting after rac view loaded a replay: background, camera and grid settings, then the
    geometry and path, the overlay, the end-of-scene marker, and the animation last (meshcat's own
    replay sent the animation first and the background and camera last)."""
    res, _ = _short_run(tmp_path, 0.3)
    with MeshcatViewer("rpr") as v:
        from rac.viz.animate import replay

        replay(v, res)
        msgs = _served_messages(v.server.web_port, until="set_animation")
    types = [m["type"] for m in msgs]
    path = [m.get("path", "") for m in msgs]
    first_rac = _first(msgs, lambda m: m.get("path", "").startswith("/meshcat"))
    assert _first(msgs, lambda m: m.get("path", "").startswith("/Background")) < first_rac
    assert _first(msgs, lambda m: m.get("path", "").startswith("/Cameras/default")) < first_rac
    assert _first(msgs, lambda m: m.get("path", "").startswith("/Grid")) < first_rac
    end = types.index("rac_scene_end")
    assert types[-1] == "set_animation" and end == len(types) - 2
    assert any(p.endswith("/rac/path") for p in path[:end]) and any("/rac/arm/" in p for p in path[:end])
    assert "rac_overlay" in types[:end]
    # every geometry the animation moves came before it
    moved = {c["path"] for c in msgs[-1]["animations"]}
    drawn = {p for t, p in zip(types[:end], path[:end]) if t == "set_object"}
    assert all(any(d.startswith(m) for d in drawn) for m in moved if "/arm/" in m)


def test_a_late_page_gets_the_streamed_scene_before_any_frame(viewer):
    """Streaming: a page that connects in the middle gets the scene (objects, their latest
    transforms) and the end-of-scene marker before the next live frame and its time."""
    viewer.frame_camera([Q0])
    viewer.set_path(np.c_[np.cos(np.linspace(0, 6, 50)), np.sin(np.linspace(0, 6, 50))])
    pub = LivePublisher(viewer, fps=1e6)
    for k in range(3):
        pub.publish(0.1 * k, Q0 + 0.01 * k, x_d=np.array([1.0, 0.5]))
    assert pub.flush()
    import threading

    got = {}
    t = threading.Thread(target=lambda: got.update(msgs=_served_messages(
        viewer.server.web_port, stop=lambda m: m["type"] == "rac_overlay" and m["data"].get("t") == 0.5)))
    t.start()
    import time

    deadline = time.monotonic() + 60
    while viewer.server.stats()["connections"] < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    pub.publish(0.5, Q0 + 0.1, x_d=np.array([1.0, 0.6]), force=True)
    pub.flush()
    t.join(60)
    msgs = got["msgs"]
    types = [m["type"] for m in msgs]
    end = types.index("rac_scene_end")
    assert types[end - 1] == "rac_overlay" and msgs[end - 1]["data"]["t"] == pytest.approx(0.2)  # the stored time
    arm = [i for i, m in enumerate(msgs[:end]) if "/rac/arm/" in m.get("path", "")]
    assert arm and types[arm[0]] == "set_object"
    # after the marker: the new frame (its time, then the arm), nothing of it before
    after = msgs[end + 1:]
    assert after[0]["type"] == "set_transform" and "/rac/arm/" in after[0]["path"]
    assert not any(m["type"] == "rac_overlay" and m["data"].get("t") == pytest.approx(0.5) for m in msgs[:end])


def test_html_to_an_unwritable_place_fails_before_the_work(tmp_path, capsys, monkeypatch):
    """--html to a directory that cannot be created, or to a directory: one line, exit 2, no replay built."""
    import rac.viz.animate as an

    res, path = _short_run(tmp_path, 0.2)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    called = []
    monkeypatch.setattr(an, "replay", lambda *a, **k: called.append(1))
    for target in (blocker / "sub" / "r.html", tmp_path):
        assert main(["view", str(path), "--html", str(target)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "--html" in err and "Traceback" not in err
    assert not called
    assert main(["view", str(path), "--paused"]) == 2
    assert "--paused is for an exported page" in capsys.readouterr().err


def test_target_and_desired_frame_are_drawn_to_show_where_they_coincide(viewer):
    """The target: an unlit dot and a ring wider than the RPR's 5 cm load sphere, both without depth test
    (drawn over the arm); the desired triad is longer and thinner than the actual one."""
    import umsgpack

    viewer.frame_camera([Q0])
    viewer.set_target(viewer.ee_position(Q0))
    M = viewer.frame_placement(Q0)
    viewer.set_frame("frame", M)
    viewer.set_frame("target_frame", M, opacity=0.45)
    msgs = [umsgpack.unpackb(m) for m in viewer._window.get_scene_messages()]
    objs = {m["path"]: m["object"] for m in msgs if m["type"] == "set_object"}
    dot, ring = objs["/meshcat/rac/target/dot"], objs["/meshcat/rac/target/ring"]
    for o in (dot, ring):
        mat = o["materials"][0]
        assert mat["type"] == "MeshBasicMaterial" and mat["depthTest"] is False and o["object"]["renderOrder"] > 0
        assert mat["color"] == 0x00C0FF
    V = np.frombuffer(ring["geometries"][0]["data"]["attributes"]["position"]["array"].data, np.float32).reshape(-1, 3)
    assert np.linalg.norm(V, axis=1).min() > 0.05  # outside the load sphere (radius 0.05 m, URDF)
    size = {p.rsplit("/", 2)[-2] + p[-1]: o["geometries"][0] for p, o in objs.items() if "frame/" in p}
    assert size["target_framex"]["width"] > 1.4 * size["framex"]["width"]
    assert size["target_framex"]["height"] < size["framex"]["height"]


def test_animate_rejects_bad_samples(viewer):
    from rac.viz.animate import animate

    with pytest.raises(ViewerError, match="increasing"):
        animate(viewer, np.array([0.0, 0.0]), np.vstack([Q0, Q0]))
    with pytest.raises(ViewerError, match="non-finite"):
        animate(viewer, np.array([0.0, 1.0]), np.vstack([Q0, Q0 * np.nan]))


def test_view_needs_a_run_or_self_motion(capsys):
    assert main(["view"]) == 2
    assert "needs a run file (RUN.npz) or --self-motion" in capsys.readouterr().err


def test_simulate_view_streams_and_closes(capsys):
    """rac simulate --view (stdin not a terminal: no waiting for a browser, no holding)."""
    assert main(["simulate", "rpr", "--frame", "ee", "--task", "planar", "--q0", "0.7", "0.3", "-0.7",
                 "--duration", "0.3", "--view"]) == 0
    out = capsys.readouterr().out
    assert "viewer: open http://127.0.0.1:" in out and "frames sent, ok" in out


def test_pose_task_streams_actual_and_desired_triads(panda):
    """With a pose trajectory the publisher draws two triads: the actual end-effector frame at
    its forward-kinematics placement and the desired frame at the trajectory's SE3."""
    from rac.task.trajectories import Fixed

    M_d = pin.SE3(pin.utils.rpyToMatrix(0.3, -0.2, 0.1), np.array([0.4, 0.1, 0.5]))
    with MeshcatViewer(panda) as v:
        v.frame_camera([PANDA_READY])
        sent = []
        orig = v.set_frame
        def spy(name, placement, **kw):
            sent.append((name, pin.SE3(placement)))
            orig(name, placement, **kw)

        v.set_frame = spy
        pub = LivePublisher(v, trajectory=Fixed(M_d), t_end=0.0)
        assert pub.pose
        assert pub.publish(0.0, PANDA_READY, x_d=M_d.translation)
        assert pub.flush()
        got = dict(sent)
        assert set(got) == {"frame", "target_frame"}
        assert got["target_frame"].isApprox(M_d)
        assert got["frame"].isApprox(Pose(panda, "panda_hand_tcp").value(PANDA_READY))
        assert v.server.stats()["received"]["set_transform"] >= 2 + 6  # the two triads and their axes


def test_geometry_meshcat_cannot_show_is_an_error_when_strict(monkeypatch):
    """Pinocchio's loader only warns when meshcat cannot show a geometry (the link is then
    missing): a warning by default, a ViewerError with strict=True. The loader is made to
    fail the way it does for an unknown mesh format."""
    from pinocchio.visualize import MeshcatVisualizer

    real = MeshcatVisualizer.loadViewerGeometryObject

    def load(self, g, kind, color=None):
        if g.name.startswith("load"):
            warnings.warn(f"Unknown mesh file format: {g.name}.ply.", UserWarning)
            return None
        return real(self, g, kind, color)

    monkeypatch.setattr(MeshcatVisualizer, "loadViewerGeometryObject", load)
    with pytest.raises(ViewerError, match="could not load some geometry.*Unknown mesh file format"):
        MeshcatViewer("rpr", strict=True)
    with pytest.warns(UserWarning, match="could not load some geometry"):
        MeshcatViewer("rpr").close()


def test_large_export_warns(viewer, tmp_path, monkeypatch):
    import rac.viz.meshcat_viewer as mv

    viewer.frame_camera([Q0])
    monkeypatch.setattr(mv, "HTML_WARN_BYTES", 1000)  # the page is ~1 MB (meshcat's JavaScript)
    with pytest.warns(UserWarning, match="browsers may fail to open it"):
        path = viewer.save_html(tmp_path / "big.html")
    assert path.stat().st_size > 1000


def test_view_self_motion_live_prints_its_url(capsys):
    assert main(["view", "--self-motion", "--hold", "0"]) == 0
    out = capsys.readouterr().out
    assert "viewer: open http://127.0.0.1:" in out and "planar task at ee fixed, r = 1" in out


def test_reproduce_view_streams_the_paper_run(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--duration", "0.3", "--view"]) == 0
    out = capsys.readouterr().out
    assert "viewer: open http://127.0.0.1:" in out and "frames sent, ok" in out
    assert (tmp_path / "adaptive.npz").is_file()


def test_self_motion_animation_from_a_given_path(viewer):
    """A manifold traced elsewhere, given as (s, q(s)): an open path plays there and back, so
    the animation has twice its duration in frames."""
    from rac.viz.animate import SELF_MOTION_RATE, animate_self_motion

    path = animation_path(PlanarPosition(load_robot("rpr"), "ee"), Q0, ds=0.02)
    n = animate_self_motion(viewer, (path.s, path.q), viewer.ee_position(Q0), fps=30)
    assert n == pytest.approx(2 * path.length / SELF_MOTION_RATE * 30 + 1, abs=2)
    assert animate_self_motion(viewer, path, viewer.ee_position(Q0), fps=30) == n


def _pose_run(panda, tmp_path):
    """A 0.4 s Panda pose run whose desired frame starts 0.05 rad off the hand's and turns, saved; and the path."""
    from rac import AdaptiveController, PaperWeighting, PinocchioPlant, PinocchioRegressor, Quadratic
    from rac.task.trajectories import MinimumJerk, PosePath

    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    task = Pose(panda, "panda_hand_tcp")
    M0 = task.value(q0)
    R_start = pin.exp3(np.array([0.05, 0.0, 0.0])) @ M0.rotation  # the hand starts 0.05 rad off
    path = PosePath(MinimumJerk(tuple(M0.translation), tuple(M0.translation + [0.02, 0.03, -0.01]), 0.3), R_start,
                    goal_rotation=pin.exp3(np.array([0.3, -0.4, 0.35])) @ M0.rotation, rotation_duration=0.3)
    reg = PinocchioRegressor(panda)
    ctrl = AdaptiveController(task, path, reg, K_r=100 * panda.mass_matrix(q0), Gamma_inv=0.02, gamma=10.0,
                              lam=-1.0, objective=Quadratic(q0, 1.0), weighting=PaperWeighting(),
                              theta_hat0=reg.parameters_of(panda), adapt=False)
    res = simulate(ctrl, PinocchioPlant(panda), q0, duration=0.4, output_period=0.01)
    return res.save(tmp_path / "pose.npz"), path


def _replay_clips(robot, run, fps, monkeypatch):
    """Replay ``run`` and return the animation's clips by node name (relative to the scene root)."""
    import meshcat

    from rac.viz.animate import replay

    got = {}
    real = meshcat.Visualizer.set_animation

    def keep(self, anim, **kw):
        got["anim"] = anim
        return real(self, anim, **kw)

    monkeypatch.setattr(meshcat.Visualizer, "set_animation", keep)
    with MeshcatViewer(robot, frame="panda_hand_tcp") as v:
        n = replay(v, run, fps=fps)
    clips = {str(p.lower()).rsplit("/rac/", 1)[-1]: c for p, c in got["anim"].clips.items()}
    return n, clips


def _quat_to_matrix(xyzw):
    x, y, z, w = xyzw
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


def test_pose_replay_draws_the_desired_frame_and_old_files_still_replay(panda, tmp_path, monkeypatch):
    """A pose run records R_d: its replay animates a second triad, the desired frame, at the path's
    SE3 (frames at the samples' times: fps = 100 with 10 ms samples), besides the actual one. A file
    saved without R_d (as before it was recorded) replays with the actual frame only."""
    path_file, path = _pose_run(panda, tmp_path)
    n, clips = _replay_clips(panda, load_run(path_file), 100, monkeypatch)
    assert n == 41 and {"frame", "target_frame"} <= set(clips)
    pos, quat = clips["target_frame"].tracks["position"], clips["target_frame"].tracks["quaternion"]
    assert pos.frames == quat.frames == list(range(n))
    for k in range(n):
        M_d = path.sample(k / 100)[0]
        np.testing.assert_allclose(pos.values[k], M_d.translation, atol=1e-9)
        np.testing.assert_allclose(_quat_to_matrix(quat.values[k]), M_d.rotation, atol=1e-9)
    # the actual triad is the hand's own frame, 0.05 rad off the desired one at the start
    actual0 = _quat_to_matrix(clips["frame"].tracks["quaternion"].values[0])
    np.testing.assert_allclose(actual0, Pose(panda, "panda_hand_tcp").value(load_run(path_file).q[0]).rotation,
                               atol=1e-9)
    assert np.linalg.norm(pin.log3(actual0.T @ _quat_to_matrix(quat.values[0]))) == pytest.approx(0.05, abs=1e-9)

    old = load_run(path_file)
    del old.signals["R_d"]
    old_file = old.save(tmp_path / "old.npz")
    assert load_run(old_file).R_d is None
    n_old, clips_old = _replay_clips(panda, load_run(old_file), 100, monkeypatch)
    assert n_old == n and "frame" in clips_old and "target_frame" not in clips_old
