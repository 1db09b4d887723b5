"""Entry point of the server process started by :class:`rac.viz.server.MeshcatServer`.

meshcat's ``ZMQWebSocketBridge`` with these changes:

* the page listens on ``--host`` only (meshcat listens on every interface), ZMQ on the
  loopback, both ports are given;
* ``/static/`` serves rac's page (:func:`rac.viz.page.served_page`: meshcat's viewer, an
  overlay, and a scene that is drawn before any animation or live frame plays);
* a page that connects gets the stored scene in rac's order (:func:`scene_messages`):
  the background, the camera and the other nodes outside ``/meshcat`` first, then the
  geometry with its properties and latest transforms, then an end-of-scene marker, then
  the animation. meshcat's own replay walks the tree from the root, and the animation is
  stored on the root: it went first (the largest message), the background and the camera
  last;
* a page that has drawn the whole scene says so (``rac_ready``); :meth:`stats` counts
  those pages (``ready``), which is what rac waits for before it streams a run;
* ``rac_batch`` carries many meshcat commands in one message (one ZMQ round trip per
  streamed frame instead of one per command); ``rac_stats`` answers with counts;
  ``rac_scene`` answers with the ordered scene (for HTML export); a ``rac_overlay``
  command (run, time) is kept (the latest value per key) and forwarded to pages;
* the process ends when its parent does: ``--parent-pid`` is polled twice a second, and
  on Linux ``PR_SET_PDEATHSIG`` (``--pdeathsig``) has the kernel send SIGTERM at once.

Prints ``zmq_url=`` and ``web_url=`` lines, then serves.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from collections import Counter

#: seconds between two checks that the parent process is still there
PARENT_POLL = 0.5


def die_with_parent(parent: int, pdeathsig: bool) -> None:
    """Exit when the process ``parent`` is gone: the kernel's parent-death signal on Linux (asked
    for here, then checked once: the parent may have died before), and a poll (see :func:`main`)."""
    if pdeathsig and sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            PR_SET_PDEATHSIG = 1
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the poll remains
            pass
    if parent and os.getppid() != parent:
        os._exit(0)


def scene_messages(tree, overlay: dict | None = None) -> list[bytes]:
    """The stored scene as the page must receive it (meshcat messages, msgpack bytes).

    Nodes outside ``/meshcat`` (background, camera, lights, grid, axes) first, then the
    ``/meshcat`` tree (each node's object, properties, transform, in tree order), then rac's
    overlay (run and time), an end-of-scene marker, and last the animations.
    """
    import umsgpack
    from meshcat.servers.tree import walk

    out: list[bytes] = []
    anims: list[bytes] = []

    def node_messages(node) -> None:
        for n in walk(node):
            if n.object is not None:
                out.append(n.object)
            out.extend(n.properties)
            if n.transform is not None:
                out.append(n.transform)
            if n.animation is not None:
                anims.append(n.animation)

    for p in tree.properties:  # the root holds only the animation in practice
        out.append(p)
    if tree.animation is not None:
        anims.append(tree.animation)
    keys = list(tree.keys())
    for key in [k for k in keys if k != "meshcat"] + [k for k in keys if k == "meshcat"]:
        node_messages(tree[key])
    if overlay:
        out.append(umsgpack.packb({"type": "rac_overlay", "path": "", "data": overlay}))
    out.append(umsgpack.packb({"type": "rac_scene_end", "path": ""}))
    return out + anims


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--zmq-port", type=int, required=True)
    ap.add_argument("--web-port", type=int, required=True)
    ap.add_argument("--parent-pid", type=int, default=0, help="exit when this process is gone")
    ap.add_argument("--pdeathsig", action="store_true", help="Linux: SIGTERM from the kernel when the parent dies")
    a = ap.parse_args(argv)
    die_with_parent(a.parent_pid, a.pdeathsig)
    for sig in (signal.SIGTERM, signal.SIGHUP):  # end the event loop and close the sockets
        signal.signal(sig, lambda signum, frame: sys.exit(0))

    import tornado.ioloop
    import tornado.web
    import umsgpack
    from meshcat.servers import zmqserver

    from rac.viz.page import served_page

    host = a.host

    class App(tornado.web.Application):
        def listen(self, port, address=None, **kw):  # meshcat calls listen(port): bind to host only
            return super().listen(port, address=host, **kw)

    class Page(tornado.web.RequestHandler):
        def get(self):
            self.set_header("Cache-Control", "no-store, no-cache, must-revalidate, max-age=0")
            self.set_header("Content-Type", "text/html; charset=utf-8")
            self.write(served_page())

    class Socket(zmqserver.WebSocketHandler):
        ready = False

        def on_message(self, message):
            try:
                msg = json.loads(message)
            except ValueError:
                return
            if msg.get("type") == "rac_ready":
                self.ready = True
                self.bridge.ready_total += 1
            elif "data" in msg:  # meshcat's capture_image answer
                self.bridge.send_image(msg["data"])

    class Bridge(zmqserver.ZMQWebSocketBridge):
        def __init__(self, *args, **kw):
            self.received = Counter()
            self.forwarded = 0
            self.connections = 0
            self.ready_total = 0
            self.overlay: dict = {}
            super().__init__(*args, **kw)

        def make_app(self):
            return App([
                (r"/static/", Page),
                (r"/static/index.html", Page),
                (r"/static/(.*)", zmqserver.StaticFileHandlerNoCache,
                 {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML}),
                (r"/", Socket, {"bridge": self}),
            ])

        def _apply(self, cmd: str, path_str: str, data: bytes) -> None:
            """One meshcat command, as meshcat's handle_zmq does it, without a ZMQ reply."""
            self.received[cmd] += 1
            if cmd == "rac_overlay":
                self.overlay.update(umsgpack.unpackb(data).get("data", {}))
                self.forward_to_websockets((cmd.encode(), path_str.encode(), data))
                return
            path = [p for p in path_str.split("/") if p]
            node = zmqserver.find_node(self.tree, path)
            cache_hit = cmd == "set_object" and node.object and node.object == data
            if not cache_hit:
                self.forward_to_websockets((cmd.encode(), path_str.encode(), data))
            if cmd == "set_transform":
                node.transform = data
            elif cmd == "set_object":
                node.object = data
                node.properties = []
            elif cmd == "set_property":
                node.properties.append(data)
            elif cmd == "set_animation":
                node.animation = data
            elif cmd == "delete":
                if path:
                    parent = zmqserver.find_node(self.tree, path[:-1])
                    if path[-1] in parent:
                        del parent[path[-1]]
                else:
                    self.tree = zmqserver.SceneTree()

        def handle_zmq(self, frames):
            cmd = frames[0].decode("utf-8")
            if cmd == "rac_batch":  # many commands in one message: [[type, path, data], ...]
                try:
                    for ctype, path_str, data in umsgpack.unpackb(frames[1]):
                        if ctype in zmqserver.MESHCAT_COMMANDS or ctype == "rac_overlay":
                            self._apply(ctype, path_str, data)
                    self.zmq_socket.send(b"ok")
                except Exception as exc:  # noqa: BLE001 - answer, never leave the client waiting
                    self.zmq_socket.send(f"error: {exc}".encode())
                return
            if cmd in zmqserver.MESHCAT_COMMANDS or cmd == "rac_overlay":
                if len(frames) != 3:
                    self.zmq_socket.send(b"error: expected 3 frames")
                    return
                self._apply(cmd, frames[1].decode("utf-8"), frames[2])
                self.zmq_socket.send(b"ok")
                return
            if cmd == "rac_stats":
                self.zmq_socket.send(json.dumps({
                    "received": dict(self.received), "forwarded": self.forwarded,
                    "websockets": len(self.websocket_pool), "connections": self.connections,
                    "ready": sum(1 for w in self.websocket_pool if w.ready), "ready_total": self.ready_total,
                }).encode("utf-8"))
                return
            if cmd == "rac_scene":
                self.zmq_socket.send(umsgpack.packb(scene_messages(self.tree, self.overlay)))
                return
            self.received[cmd] += 1
            super().handle_zmq(frames)

        def forward_to_websockets(self, frames):
            self.forwarded += len(self.websocket_pool)
            super().forward_to_websockets(frames)

        def send_scene(self, websocket):
            self.connections += 1
            for msg in scene_messages(self.tree, self.overlay):
                websocket.write_message(msg, binary=True)

    # commands come from the process that started the server: ZMQ binds to the loopback only
    shown = "127.0.0.1" if host in ("0.0.0.0", "", "::") else host
    bridge = Bridge(zmq_url=f"tcp://127.0.0.1:{a.zmq_port}", host=shown, port=a.web_port)
    if a.parent_pid:
        def check_parent() -> None:
            if os.getppid() != a.parent_pid:
                bridge.ioloop.stop()

        tornado.ioloop.PeriodicCallback(check_parent, PARENT_POLL * 1000).start()
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}")
    sys.stdout.flush()
    try:
        bridge.run()
    except (KeyboardInterrupt, SystemExit):
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
