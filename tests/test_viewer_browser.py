"""The viewer in a real browser: headless Chromium screenshots of exported and live pages.

Chromium is required in CI (``.ci/run`` installs it): without it these tests fail
when ``CI`` is set and are skipped otherwise.
"""

import os

import numpy as np
import pytest

from rac.cli import main
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.robot import load_robot
from rac.robot.rpr import Q0_PAPER, from_paper
from rac.sim import simulate
from rac.viz.animate import replay
from rac.viz.meshcat_viewer import MeshcatViewer
from rac.viz.screenshot import HeadlessBrowser, dump_dom, find_chromium, screenshot
from rac.viz.server import wait_for_browser
from rac.viz.stream import LivePublisher, path_points

W, H = 480, 360
Q0 = from_paper(np.asarray(Q0_PAPER))


@pytest.fixture(scope="module", autouse=True)
def chromium():
    exe = find_chromium()
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("Chromium is missing in CI (.ci/run should have installed it)")
        pytest.skip("no Chromium (apt-get install chromium)")
    return exe


def _image(path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"), dtype=float)


def _red(img):  # the RPR arm's load sphere, (0.8, 0.1, 0.1) shaded
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > 120) & (g < 0.45 * r) & (b < 0.45 * r)


def _blue(img):  # link 1, (0.2, 0.4, 0.8) shaded
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (b > 120) & (r < 0.5 * b) & (g < 0.8 * b) & (g > 0.3 * b)


def _magenta(img):  # the end-effector trace
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > 140) & (b > 0.3 * r) & (g < 0.4 * r)


def _cyan(img):  # the target x_d: unlit 0x00C0FF (0, 192, 255), drawn over everything
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r < 60) & (np.abs(g - 192) < 30) & (b > 225)


def _rac_background(img):
    """Fraction of the picture's corners (5 % strips left and right, where nothing is drawn) in rac's
    background gradient: (247, 247, 247) at the top to (199, 204, 214) at the bottom, grey (r ≈ g ≈ b
    within 16), not meshcat's default sky blue (135, 206, 250) to midnight blue (25, 25, 112)."""
    h, w = img.shape[:2]
    strip = np.concatenate([img[:, : w // 20].reshape(-1, 3), img[:, -w // 20:].reshape(-1, 3)])
    grey = (np.ptp(strip, axis=1) < 20) & (strip.min(axis=1) > 185)
    return float(grey.mean())


def _near(mask, xy, radius):
    """Fraction of the mask's pixels within ``radius`` px of ``xy`` (column, row)."""
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return 0.0
    d = np.hypot(cols - xy[0], rows - xy[1])
    return float(np.mean(d < radius))


def _load_center(v, q):
    ee = v.ee_position(q)
    return v.pixel_of(ee + [0, 0, 0.03], W, H)  # the load sphere sits 3 cm above the ee frame


def _short_run(tmp_path, duration):
    cfg = PaperConfig(duration=duration)
    ctrl, plant, q0 = build_adaptive(cfg)
    res = simulate(ctrl, plant, q0, duration=duration)
    return res, res.save(tmp_path / "run.npz")


def test_exported_replay_shows_the_arm_where_framed_and_moves(tmp_path):
    """rac view RUN.npz --html: the page opened offline shows the arm where the camera puts it,
    and two animation times show it at two places (the load sphere moves as predicted)."""
    res, run = _short_run(tmp_path, 1.0)
    html = tmp_path / "replay.html"
    assert main(["view", str(run), "--html", str(html)]) == 0
    shots = {}
    for t in (0.0, 0.9):
        shots[t] = _image(screenshot(html.as_uri() + f"#t={t}", tmp_path / f"t{t}.png", size=(W, H)))
    img0, img1 = shots[0.0], shots[0.9]
    assert img0.std() > 10  # not blank
    # where the framing puts the load sphere at those times (same camera as the export)
    with MeshcatViewer("rpr") as v:
        pick = np.linspace(0, len(res.q) - 1, 24).round().astype(int)
        v.frame_camera([res.q[i] for i in pick], np.vstack([v.to_world(res.x_d), [v.ee_position(q) for q in res.q]]))
        k1 = int(np.argmin(np.abs(res.t - 0.9)))
        p0, p1 = _load_center(v, res.q[0]), _load_center(v, res.q[k1])
        xd0, xd1 = (v.pixel_of(v.to_world(res.x_d[k]), W, H) for k in (0, k1))
    assert np.hypot(p1[0] - p0[0], p1[1] - p0[1]) > 20  # the arm moved on screen
    for img, p in ((img0, p0), (img1, p1)):
        red = _red(img)
        assert red.sum() > 30
        assert _near(red, p, 25) > 0.8  # the red pixels are the load sphere, where predicted
        assert _blue(img).sum() > 200  # link 1
    # the pictures differ where the arm is, and the trace has grown by t = 0.9
    assert np.abs(img1 - img0).max(axis=2).__gt__(60).sum() > 200
    assert _magenta(img1).sum() > _magenta(img0).sum() + 20
    # the target x_d is visible (its ring, cyan, around the load sphere that hides its centre) where
    # the run's x_d is, at both times; and the overlay's legend swatches are in the top left corner
    for img, xd in ((img0, xd0), (img1, xd1)):
        ora = _cyan(img)
        assert ora[: H // 3, : W // 2].sum() > 4  # the legend's target swatch
        ring = ora.copy()
        ring[: H // 3, : W // 2] = False
        assert ring.sum() > 40 and _near(ring, xd, 30) > 0.9
    legend = img0[: H // 3, : W // 2]
    assert _magenta(legend).sum() > 10  # the trace's swatch
    green = (legend[..., 1] > 120) & (legend[..., 0] < 0.6 * legend[..., 1]) & (legend[..., 2] < 0.6 * legend[..., 1])
    assert green.sum() > 10  # the desired path's swatch
    # the overlay says which run this is, and its time follows the #t= seek (speed 1: t = 0.9 s)
    dom = dump_dom(html.as_uri() + "#t=0.9", size=(W, H))
    assert 'data-rac-ready="1"' in dom
    assert "rpr · planar position task" in dom and "t = 0.90 s / 1.00 s" in dom
    assert "desired path" in dom and "end-effector trace" in dom and "target x_d" in dom


def test_exported_replay_loads_paused_then_waits_or_plays(tmp_path, capsys):
    """An export starts paused until it has drawn its scene: with --paused it then waits for a click
    (the arm still at q(0), the time 0, a play button shown); without it, it plays (the time moves)."""
    res, run = _short_run(tmp_path, 1.0)
    html = tmp_path / "paused.html"
    assert main(["view", str(run), "--html", str(html), "--paused", "--speed", "0.25"]) == 0
    assert "paused, then waits for a click on play" in capsys.readouterr().out
    img = _image(screenshot(html.as_uri(), tmp_path / "paused.png", size=(W, H), budget_ms=6000))
    with MeshcatViewer("rpr") as v:
        pick = np.linspace(0, len(res.q) - 1, 24).round().astype(int)
        v.frame_camera([res.q[i] for i in pick], np.vstack([v.to_world(res.x_d), [v.ee_position(q) for q in res.q]]))
        p0 = _load_center(v, res.q[0])
    assert _rac_background(img) > 0.9
    assert _near(_red(img), p0, 25) > 0.8  # at q(0) after 6 s of page time: it did not play
    scene = img.copy()
    scene[: H // 3, : W // 2] = 0  # not the legend
    mag = _magenta(scene)
    rows, cols = np.nonzero(mag)
    assert np.sum(np.hypot(cols - p0[0], rows - p0[1]) > 40) == 0  # its first frame: no trace yet
    dom = dump_dom(html.as_uri(), size=(W, H), budget_ms=6000)
    assert 'data-rac-ready="1"' in dom and "t = 0.00 s" in dom
    assert '<button style="">' in dom or "<button>" in dom  # the play button is shown
    html2 = tmp_path / "plays.html"
    assert main(["view", str(run), "--html", str(html2), "--speed", "0.05"]) == 0  # 20 s: still playing
    dom = dump_dom(html2.as_uri(), size=(W, H), budget_ms=6000)
    import re

    t = float(re.search(r"t = ([0-9.]+) s / 1.00 s", dom).group(1))
    assert t > 0.0 and '<button style="display: none;">' in dom  # it plays once loaded


def test_served_replay_shows_rac_scene_within_the_first_second(tmp_path):
    """rac view RUN.npz served: a page opened after the replay was loaded shows rac's background, its
    camera and the arm (the load sphere where the camera puts it) 1 s after it opened."""
    res, _ = _short_run(tmp_path, 1.0)
    with MeshcatViewer("rpr") as v:
        replay(v, res, speed=0.1)  # a 10 s animation: its message is the largest
        img = _image(screenshot(v.url, tmp_path / "first.png", size=(W, H), budget_ms=1000))
        p0 = _load_center(v, res.q[0])
    assert _rac_background(img) > 0.9
    red = _red(img)
    assert red.sum() > 30 and _near(red, p0, 30) > 0.8
    assert _blue(img).sum() > 200


def test_live_viewer_shows_the_arm_after_publishing(tmp_path):
    with MeshcatViewer("rpr", strict=True) as v:
        v.frame_camera([Q0])
        v.display(Q0)
        img = _image(screenshot(v.url, tmp_path / "live.png", size=(W, H), budget_ms=4000))
        assert v.server.stats()["connections"] >= 1  # the page received the scene over its websocket
        assert _near(_red(img), _load_center(v, Q0), 25) > 0.8
        assert _blue(img).sum() > 200


def test_streaming_a_simulation_delivers_frames(tmp_path):
    """A browser connected to the live viewer while the paper's run (0.5 s) streams: the
    server forwards the frames to it, the run is the same as without viewer, and the page
    ends with the arm at its last pose and the trace drawn."""
    cfg = PaperConfig(duration=0.5)
    ctrl, plant, q0 = build_adaptive(cfg)
    ref = simulate(ctrl, plant, q0, duration=0.5)
    with MeshcatViewer("rpr", strict=True) as v:
        path = v.to_world(path_points(cfg.circle(), 0, 5.0))
        v.frame_camera([q0], path)
        v.set_path(path)
        v.display(q0)
        with HeadlessBrowser(v.url, size=(320, 240)):
            assert wait_for_browser(v.server, 60)  # the page has drawn the scene (rac_ready)
            assert v.server.stats()["ready"] == 1
            before = v.server.stats()["forwarded"]
            pub = LivePublisher(v, fps=200, trajectory=cfg.circle(), t_end=0.5)
            res = simulate(ctrl, plant, q0, duration=0.5, on_sample=pub)
            assert pub.flush()
            stats = v.server.stats()
        np.testing.assert_array_equal(res.q, ref.q)
        assert pub.frames >= 5 and pub.failed is None
        assert stats["forwarded"] - before >= pub.frames  # every frame reached the browser
        assert stats["received"]["set_transform"] >= pub.frames
        img = _image(screenshot(v.url, tmp_path / "after.png", size=(W, H), budget_ms=4000))
        assert _near(_red(img), _load_center(v, res.q[-1]), 25) > 0.8
        assert _magenta(img).sum() > 10


def test_panda_meshes_render(tmp_path):
    """Panda's example-robot-data meshes (COLLADA) arrive in the page: the arm's light grey
    pixels fill the region the camera frames."""
    q = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])
    robot = load_robot("panda", with_geometry=True, locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    with MeshcatViewer(robot, strict=True) as v:
        v.frame_camera([q])
        v.display(q)
        M = v.frame_placement(q)
        v.set_target(M.translation)  # x_d at the hand, as when the task is tracked
        v.set_frame("frame", M)
        v.set_frame("target_frame", M, opacity=0.45)
        html = v.save_html(tmp_path / "panda.html")
        base = v.pixel_of(np.zeros(3), W, H)
        hand = v.pixel_of(v.ee_position(q), W, H)
        L = v.pixel_of(M.translation + 1.3 * 0.12 * v.radius * M.rotation[:, 2], W, H)  # the desired z tip
    img = _image(screenshot(html.as_uri(), tmp_path / "panda.png", size=(W, H), budget_ms=8000))
    ora = _cyan(img)
    ora[: H // 3, : W // 2] = False  # not the legend
    assert ora.sum() > 30 and _near(ora, hand, 40) > 0.9  # the target shows at the hand
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    pale_blue = (b > 200) & (r > 120) & (r < 200) & (g > 140) & (g < 215)  # (153, 179, 240) at 0.45 opacity
    assert _near(pale_blue, L, 25) > 0 and pale_blue.sum() > 5  # the desired triad sticks out
    grey = (img.min(axis=2) > 200) & (np.ptp(img, axis=2) < 12)  # white-grey links
    dark = img.max(axis=2) < 70  # the black joint covers
    assert grey.sum() > 2000 and dark.sum() > 100
    rows, cols = np.nonzero(grey | dark)
    box = (cols.min(), rows.min(), cols.max(), rows.max())
    for x, y in (base, hand):
        assert box[0] - 15 <= x <= box[2] + 15 and box[1] - 15 <= y <= box[3] + 15


def test_exported_self_motion_keeps_the_end_effector_in_place(tmp_path):
    """rac view --self-motion --html: at two animation times link 1 is elsewhere on screen but
    the load sphere (the end-effector) is at the same pixels."""
    html = tmp_path / "sm.html"
    assert main(["view", "--self-motion", "--html", str(html)]) == 0
    a = _image(screenshot(html.as_uri() + "#t=1.0", tmp_path / "a.png", size=(W, H)))
    b = _image(screenshot(html.as_uri() + "#t=6.0", tmp_path / "b.png", size=(W, H)))
    ra, rb = _red(a), _red(b)
    assert ra.sum() > 30 and rb.sum() > 30
    ca = np.array(np.nonzero(ra)).mean(axis=1)
    cb = np.array(np.nonzero(rb)).mean(axis=1)
    assert np.hypot(*(ca - cb)) < 3  # the end-effector did not move
    ba, bb = _blue(a), _blue(b)
    assert (ba ^ bb).sum() > 0.5 * min(ba.sum(), bb.sum())  # link 1 did
