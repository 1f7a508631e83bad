"""The tick's HTTP: a POST on one kept-alive `http.client` connection.

A tick runs inside MATRX's loop, 20 times a second. httpx builds a dozen objects for every
request (URL, headers, request, response, streams) and costs some 0.4 ms of Python before
the server is even asked; the standard library's connection builds a handful, which also
keeps the garbage collector quiet. Everything else the client sends goes through httpx."""

from __future__ import annotations

import http.client
import socket
from typing import Dict, Optional, Tuple
from urllib.parse import urlsplit

from .errors import RequestTimeout, TransportError

# A kept-alive connection the server has closed in the meantime fails like this on reuse.
_STALE = (http.client.RemoteDisconnected, BrokenPipeError, ConnectionResetError, ConnectionAbortedError)


class TickLine:
    def __init__(self, base_url: str, headers: Dict[str, str]):
        url = urlsplit(base_url)
        if url.scheme not in ("http", "https") or not url.hostname:
            raise TransportError(f"not an http(s) URL: {base_url!r}")
        self._https = url.scheme == "https"
        self._host = url.hostname
        self._port = url.port
        self._prefix = url.path.rstrip("/")
        self._headers = {**headers, "Content-Type": "application/json"}
        self._conn: Optional[http.client.HTTPConnection] = None

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def post(self, path: str, content: bytes, timeout: float) -> Tuple[int, bytes]:
        """(status, body) of POST `path`; TransportError/RequestTimeout when there is none."""
        what = f"POST {path}"
        for reused in (self._conn is not None, False):
            conn = self._conn
            if conn is None:
                cls = http.client.HTTPSConnection if self._https else http.client.HTTPConnection
                conn = self._conn = cls(self._host, self._port, timeout=timeout)
            else:
                conn.timeout = timeout
                if conn.sock is not None:
                    conn.sock.settimeout(timeout)
            try:
                conn.request("POST", self._prefix + path, body=content, headers=self._headers)
                response = conn.getresponse()
                body = response.read()
                if response.will_close:
                    self.close()
                return response.status, body
            except (socket.timeout, TimeoutError) as e:
                self.close()
                raise RequestTimeout(f"{what}: no answer in {timeout * 1000:.0f} ms") from e
            except _STALE as e:
                self.close()
                if reused:
                    continue  # the server closed the idle connection: one fresh try
                raise TransportError(f"{what}: {e}") from e
            except (OSError, http.client.HTTPException) as e:
                self.close()
                raise TransportError(f"{what}: {e}") from e
        raise TransportError(f"{what}: the connection closed twice")  # unreachable: the loop returns or raises
