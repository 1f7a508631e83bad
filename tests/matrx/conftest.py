"""A live cpmem for the MATRX world: `cpmem serve` from CPMEM_BIN on a free port with a
fresh data directory and an admin key; the robot gets a robot key of its own.

Without CPMEM_BIN or MATRX the tests skip with the reason, except under CI=true, where
they fail: CI must run them."""

from __future__ import annotations

import os
import secrets
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))


def _missing(reason: str):
    if os.environ.get("CI") == "true":
        pytest.fail(reason)
    pytest.skip(reason)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def server():
    try:
        import matrx  # noqa: F401
    except ImportError:
        _missing("matrx is not installed; run scripts/matrx-test.sh")
    binary = os.environ.get("CPMEM_BIN")
    if not binary or not Path(binary).is_file():
        _missing(f"CPMEM_BIN must name a built cpmem binary (got {binary!r}); run scripts/matrx-test.sh")
    port = _free_port()
    admin_key = "cpmem_" + secrets.token_urlsafe(32)
    data = tempfile.TemporaryDirectory()
    env = dict(os.environ, CPMEM_BIND=f"127.0.0.1:{port}", CPMEM_DATA_DIR=data.name,
               CPMEM_ADMIN_KEY=admin_key, CPMEM_LOG="warn")
    proc = subprocess.Popen([binary, "serve"], env=env)
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            if httpx.get(f"{base}/health", timeout=1).status_code == 200:
                break
        except httpx.HTTPError:
            pass
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"cpmem serve did not come up on {base} (exit {proc.poll()})")
        time.sleep(0.1)
    admin = httpx.Client(base_url=base, headers={"Authorization": f"Bearer {admin_key}"}, timeout=10)
    robot = admin.post("/v1/keys", json={"name": "matrx-robot", "role": "robot"})
    robot.raise_for_status()
    yield {"base": base, "admin": admin, "robot_key": robot.json()["secret"]}
    admin.close()
    proc.terminate()
    proc.wait(timeout=10)
    data.cleanup()
