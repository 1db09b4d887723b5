"""Entry point of the server process started by :class:`rac.viz.server.MeshcatServer`.

meshcat's ``ZMQWebSocketBridge`` with four changes: the page listens on ``--host``
only (meshcat listens on every interface), ZMQ on the loopback, both ports are given;
a ``rac_batch`` request carries many meshcat commands in one message (one ZMQ round
trip per streamed frame instead of one per command); a ``rac_stats`` request answers
with counts of the commands received and of the messages forwarded to browsers.
Prints ``zmq_url=`` and ``web_url=`` lines, then serves.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--zmq-port", type=int, required=True)
    ap.add_argument("--web-port", type=int, required=True)
    a = ap.parse_args(argv)

    import tornado.web
    from meshcat.servers import zmqserver

    host = a.host

    class App(tornado.web.Application):
        def listen(self, port, address=None, **kw):  # meshcat calls listen(port): bind to host only
            return super().listen(port, address=host, **kw)

    class Bridge(zmqserver.ZMQWebSocketBridge):
        def __init__(self, *args, **kw):
            self.received = Counter()
            self.forwarded = 0
            self.connections = 0
            super().__init__(*args, **kw)

        def make_app(self):
            return App([
                (r"/static/(.*)", zmqserver.StaticFileHandlerNoCache,
                 {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML}),
                (r"/", zmqserver.WebSocketHandler, {"bridge": self}),
            ])

        def _apply(self, cmd: str, path_str: str, data: bytes) -> None:
            """One meshcat command, as meshcat's handle_zmq does it, without a ZMQ reply."""
            self.received[cmd] += 1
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
                import umsgpack

                try:
                    for ctype, path_str, data in umsgpack.unpackb(frames[1]):
                        if ctype in zmqserver.MESHCAT_COMMANDS:
                            self._apply(ctype, path_str, data)
                    self.zmq_socket.send(b"ok")
                except Exception as exc:  # noqa: BLE001 - answer, never leave the client waiting
                    self.zmq_socket.send(f"error: {exc}".encode())
                return
            if cmd == "rac_stats":
                self.zmq_socket.send(json.dumps({
                    "received": dict(self.received), "forwarded": self.forwarded,
                    "websockets": len(self.websocket_pool), "connections": self.connections,
                }).encode("utf-8"))
                return
            self.received[cmd] += 1
            super().handle_zmq(frames)

        def forward_to_websockets(self, frames):
            self.forwarded += len(self.websocket_pool)
            super().forward_to_websockets(frames)

        def send_scene(self, websocket):
            self.connections += 1
            super().send_scene(websocket)

    # commands come from the process that started the server: ZMQ binds to the loopback only
    shown = "127.0.0.1" if host in ("0.0.0.0", "", "::") else host
    bridge = Bridge(zmq_url=f"tcp://127.0.0.1:{a.zmq_port}", host=shown, port=a.web_port)
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}")
    sys.stdout.flush()
    try:
        bridge.run()
    except KeyboardInterrupt:  # pragma: no cover
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
