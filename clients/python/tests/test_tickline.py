"""The tick's own connection, against a small real HTTP server (no cpmem needed): it keeps
the connection alive, and when the server closed an idle one it reconnects once."""

from __future__ import annotations

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from cpmem_client import Client, NotFoundError

ANSWER = {"matches": [], "total": 0, "unknown": [{"key": "object", "value": "large1"}]}


class Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"  # keep-alive unless the handler says otherwise
    connections = set()

    def do_POST(self):
        self.rfile.read(int(self.headers["Content-Length"]))
        Handler.connections.add(self.client_address)
        status, body = (404, {"error": {"code": "not_found", "message": "no such episode"}}) \
            if "/episodes/" in self.path else (200, ANSWER)
        data = json.dumps(body).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)
        if self.server.drop_after_answer:
            # Close without saying so, as a server closing an idle connection does.
            self.wfile.flush()
            self.close_connection = True

    def log_message(self, *args):
        pass


@pytest.fixture()
def http_server():
    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    server.drop_after_answer = False
    Handler.connections = set()
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield server
    server.shutdown()
    server.server_close()


def test_ticks_share_one_connection_and_errors_decode(http_server):
    with Client(f"http://127.0.0.1:{http_server.server_address[1]}", "cpmem_x") as c:
        for _ in range(5):
            assert c.match([{"object": "large1"}]).unknown[0].value == "large1"
        assert len(Handler.connections) == 1
        with pytest.raises(NotFoundError):
            c.match([{"object": "x"}], "no-such-episode")


def test_a_connection_the_server_closed_is_replaced(http_server):
    http_server.drop_after_answer = True
    with Client(f"http://127.0.0.1:{http_server.server_address[1]}", "cpmem_x") as c:
        for _ in range(3):
            assert c.match([{"object": "large1"}]).total == 0
    assert len(Handler.connections) == 3
