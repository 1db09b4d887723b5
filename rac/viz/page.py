"""rac's viewer page: meshcat's viewer, an overlay, and a scene drawn before anything plays.

Both pages (served by :mod:`rac.viz._server_main`, exported by
:meth:`rac.viz.MeshcatViewer.save_html`) run meshcat's ``MeshCat.Viewer`` with
``RAC.install``, which wraps the viewer's ``handle_command``:

* messages up to the end-of-scene marker (``rac_scene_end``, sent by rac's server after
  the stored scene, and last in an export's scene) are applied as they come; after the
  marker every later message (the animation, live frames) waits until the page has drawn
  the scene (two animation frames), then they are applied in order and the page tells
  the server ``rac_ready``;
* ``rac_overlay`` messages (run, legend, live time) update the overlay in the top left
  corner: the run, the time (``t0 + speed × animation time`` for a replay, following the
  ``Animations`` scrubber and a ``#t=`` seek; the newest streamed time for a live run),
  and a legend (a click on the run's line hides or shows it);
* an export loads its scene in slices (the page shows how far it got), starts paused,
  then plays (``autoplay``) or waits for a click on "play"; ``#t=SECONDS`` (animation
  time) seeks there and stays paused, also when the hash changes later.
"""

from __future__ import annotations

import base64
import json
import os

CSS = """
#rac-overlay { position: absolute; left: 8px; top: 8px; z-index: 10; max-width: 46vw;
  font: 12px/1.35 system-ui, -apple-system, "Segoe UI", sans-serif; color: #222;
  background: rgba(255, 255, 255, 0.82); border: 1px solid #bbb; border-radius: 4px; padding: 6px 8px; }
#rac-overlay .rac-title { font-weight: 600; }
#rac-overlay .rac-time { font-variant-numeric: tabular-nums; }
#rac-overlay .rac-legend span.sw { display: inline-block; width: 14px; height: 4px; margin: 0 4px 2px 0;
  vertical-align: middle; border-radius: 2px; }
#rac-overlay .rac-status { color: #8a4b00; }
#rac-overlay button { font: inherit; padding: 1px 10px; margin-top: 3px; cursor: pointer; }
"""

JS = r"""
(function () {
  var RAC = window.RAC = {};
  function el(tag, cls, parent) {
    var e = document.createElement(tag);
    if (cls) { e.className = cls; }
    if (parent) { parent.appendChild(e); }
    return e;
  }
  RAC.install = function (viewer, opts) {
    opts = opts || {};
    var meta = {};
    var queue = null;
    var box = el("div", null, document.body);
    box.id = "rac-overlay";
    var title = el("div", "rac-title", box), info = el("div", "rac-info", box);
    var time = el("div", "rac-time", box), legend = el("div", "rac-legend", box);
    var status = el("div", "rac-status", box), button = el("button", null, box);
    button.textContent = "\u25B6 play";
    button.style.display = "none";
    button.onclick = function () { RAC.play(); };
    title.title = "click: hide or show the legend";
    title.style.cursor = "pointer";
    title.onclick = function () { legend.style.display = legend.style.display ? "" : "none"; };
    RAC.viewer = viewer;
    RAC.ready = false;
    RAC.status = function (text) { status.textContent = text || ""; status.style.display = text ? "" : "none"; };
    function draw() {
      title.textContent = meta.title || "";
      info.textContent = meta.info || "";
      legend.innerHTML = "";
      (meta.legend || []).forEach(function (item) {
        var row = el("div", null, legend), sw = el("span", "sw", row);
        sw.style.background = item[1];
        if (item[2]) { sw.style.height = "8px"; sw.style.width = "8px"; sw.style.borderRadius = "50%";
                       sw.style.border = "2px solid " + item[1]; sw.style.background = "transparent"; }
        row.appendChild(document.createTextNode(item[0]));
      });
    }
    function animTime() {
      var a = viewer.animator;
      if (!a || !(a.duration > 0) || !a.actions.length) { return null; }
      return a.actions.reduce(function (m, x) { return Math.max(m, x.time); }, 0);
    }
    RAC.time = function () {  // simulated time shown, s (null: none yet)
      var ta = animTime();
      if (ta !== null) { return (meta.t0 || 0) + ta * (meta.speed || 1); }
      return (meta.t === undefined) ? null : meta.t;
    };
    function tick() {
      var t = RAC.time();
      var end = meta.t_end ? " / " + meta.t_end.toFixed(2) + " s" : "";
      time.textContent = (t === null) ? "" : "t = " + t.toFixed(2) + " s" + end;
      var a = viewer.animator;
      var paused = RAC.ready && a && a.duration > 0 && !a.playing;
      button.style.display = paused ? "" : "none";
      requestAnimationFrame(tick);
    }
    requestAnimationFrame(tick);
    var handle = viewer.handle_command.bind(viewer);
    function apply(cmd) {
      if (cmd.type === "rac_overlay") { Object.assign(meta, cmd.data || {}); draw(); return; }
      if (cmd.type === "rac_scene_end") { sceneEnd(); return; }
      if (cmd.type === "set_animation" && opts.paused) { cmd.options = cmd.options || {}; cmd.options.play = false; }
      handle(cmd);
    }
    viewer.handle_command = function (cmd) {
      if (queue) { queue.push(cmd); return; }
      apply(cmd);
    };
    function sceneEnd() {
      queue = [];
      RAC.status("drawing the scene\u2026");
      viewer.set_dirty();
      var done = false;
      function finish() {
        if (done) { return; }
        done = true;
        var q = queue;
        queue = null;
        q.forEach(apply);
        RAC.ready = true;
        RAC.status("");
        document.body.setAttribute("data-rac-ready", "1");
        if (viewer.connection && viewer.connection.readyState === 1) {
          viewer.connection.send(JSON.stringify({type: "rac_ready"}));
        }
        if (opts.onready) { opts.onready(); }
      }
      requestAnimationFrame(function () { requestAnimationFrame(finish); });
      setTimeout(finish, 3000);  // a hidden tab runs no animation frames: go on without them
    }
    RAC.play = function () {
      var a = viewer.animator;
      if (a && a.duration > 0) { if (!a.actions.some(function (x) { return x.time > 0; })) { a.reset(); } a.play(); }
    };
    RAC.seek = function (t) {
      var a = viewer.animator;
      // meshcat's seek moves active actions only: activate them (play), stop the clock (pause)
      if (a && a.duration > 0) { a.play(); a.pause(); a.seek(Math.min(t, a.duration)); }
    };
    draw();
    RAC.status(opts.loading || "");
    return RAC;
  };
  RAC.hashTime = function () {
    var m = /[#&]t=([0-9.eE+-]+)/.exec(window.location.hash);
    return m ? parseFloat(m[1]) : null;
  };
  function bytes(s) {
    var bin = atob(s), n = bin.length, u = new Uint8Array(n);
    for (var i = 0; i < n; i++) { u[i] = bin.charCodeAt(i); }
    return u;
  }
  // an export: apply the embedded scene in slices (the page stays responsive and shows progress)
  RAC.load = function (viewer, messages, autoplay) {
    var i = 0, total = 0;
    messages.forEach(function (m) { total += m.length; });
    var done = 0;
    function slice() {
      var start = Date.now();
      while (i < messages.length && Date.now() - start < 50) {
        done += messages[i].length;
        viewer.handle_command_bytearray(bytes(messages[i]));
        messages[i] = null;
        i += 1;
      }
      if (i < messages.length) {
        if (!RAC.ready) { RAC.status("loading the scene: " + Math.round(100 * done / total) + " %"); }
        setTimeout(slice, 0);
      }
    }
    setTimeout(slice, 0);
  };
  RAC.startExport = function (autoplay) {
    var t = RAC.hashTime();
    // paused: at the animation's start (its first frame applied: the trace not drawn yet)
    if (t !== null) { RAC.seek(t); } else if (autoplay) { RAC.play(); } else { RAC.seek(0); }
    window.addEventListener("hashchange", function () {
      var t = RAC.hashTime();
      if (t !== null) { RAC.seek(t); }
    });
  };
})();
"""


#: load time of an export (low, high), s: a fixed part (the viewer script, the first frame) and a part per
#: MB of scene. Measured in headless Chromium, software WebGL, 2 cores: a 4 s Panda replay (17.7 MB, nearly
#: all of it the COLLADA meshes) was drawn after 24-27 s with the load average at 15 (Chromium's own start
#: 2.5 s); meshcat's page took 13-18 s on a quieter machine. A browser with a GPU is at the low end.
LOAD_FIXED_S = (2.0, 5.0)
LOAD_S_PER_MB = (0.7, 1.5)


def expected_load_seconds(size_bytes: int) -> tuple[float, float]:
    """A (low, high) estimate of the seconds a browser takes to load an exported page of
    ``size_bytes`` and draw its scene (software rendering is the high end)."""
    mb = size_bytes / 1e6
    return LOAD_FIXED_S[0] + LOAD_S_PER_MB[0] * mb, LOAD_FIXED_S[1] + LOAD_S_PER_MB[1] * mb


def _viewer_js_path() -> str:
    from meshcat.servers.zmqserver import VIEWER_ROOT

    return os.path.join(VIEWER_ROOT, "main.min.js")


def served_page() -> str:
    """The page rac's meshcat server serves at ``/static/`` (meshcat's viewer script from the server)."""
    return f"""<!DOCTYPE html>
<html><head><meta charset=utf-8><title>rac viewer</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }} {CSS}</style>
</head><body>
<div id="meshcat-pane"></div>
<script type="text/javascript" src="main.min.js"></script>
<script>{JS}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
RAC.install(viewer, {{loading: "waiting for the scene\\u2026"}});
try {{ viewer.connect(); }} catch (e) {{ RAC.status("not connected to the meshcat server: " + e); }}
</script>
</body></html>
"""


def export_page(messages: list[bytes], *, autoplay: bool = True) -> str:
    """One self-contained HTML page showing the scene ``messages`` (meshcat msgpack commands in
    the order to apply them, from the server's ``rac_scene``), meshcat's viewer script inlined.

    The animation starts paused; once the page has drawn the whole scene it plays
    (``autoplay``) or waits for a click on "play"."""
    with open(_viewer_js_path(), encoding="utf-8") as f:
        viewer_js = f.read()
    data = json.dumps([base64.b64encode(m).decode("ascii") for m in messages])
    play = "true" if autoplay else "false"
    return f"""<!DOCTYPE html>
<html><head><meta charset=utf-8><title>rac replay</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }} {CSS}</style>
</head><body>
<div id="meshcat-pane"></div>
<script>{viewer_js}</script>
<script>{JS}</script>
<script id="rac-scene" type="application/json">{data}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
RAC.install(viewer, {{paused: true, loading: "loading the scene\\u2026",
                     onready: function () {{ RAC.startExport({play}); }}}});
RAC.load(viewer, JSON.parse(document.getElementById("rac-scene").textContent), {play});
</script>
</body></html>
"""
