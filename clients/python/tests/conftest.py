"""Starts a real `cpmem serve` from the binary named by CPMEM_BIN, on a free port with a
fresh data directory, and gives the tests a robot client and an admin HTTP client.

Without CPMEM_BIN the tests are skipped with a loud reason, except under CI=true,
where they fail: CI must run them."""

from __future__ import annotations

import os
import secrets
import socket
import subprocess
import tempfile
import time
from pathlib import Path

import httpx
import pytest

from cpmem_client import Client

REPO = Path(__file__).resolve().parents[3]
# The co-learning study data: CPMEM_STUDY_DATA, else the folder beside the repository
# (a relative path is relative to the repository, as for cargo's tests).
STUDY_FILE = REPO / os.environ.get("CPMEM_STUDY_DATA", "../shared/data/co-learning") / "raw-data.json"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def server():
    binary = os.environ.get("CPMEM_BIN")
    if not binary or not Path(binary).is_file():
        reason = f"CPMEM_BIN must name a built cpmem binary (got {binary!r}); run scripts/python-client-test.sh"
        if os.environ.get("CI") == "true":
            pytest.fail(reason)
        pytest.skip(reason)
    port = _free_port()
    admin_key = "cpmem_" + secrets.token_urlsafe(32)
    data = tempfile.TemporaryDirectory()
    env = dict(os.environ, CPMEM_BIND=f"127.0.0.1:{port}", CPMEM_DATA_DIR=data.name,
               CPMEM_ADMIN_KEY=admin_key, CPMEM_LOG="warn")
    proc = subprocess.Popen([binary, "serve"], env=env)
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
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
    created = admin.post("/v1/keys", json={"name": "pytest-robot", "role": "robot"})
    created.raise_for_status()
    operator = admin.post("/v1/keys", json={"name": "pytest-operator", "role": "operator"}).json()["secret"]
    imported = admin.post("/v1/import", content=STUDY_FILE.read_bytes(),
                          headers={"content-type": "application/json"})
    imported.raise_for_status()
    yield {"base": base, "robot_key": created.json()["secret"], "admin": admin, "operator_key": operator}
    admin.close()
    proc.terminate()
    proc.wait(timeout=10)
    data.cleanup()


@pytest.fixture()
def client(server):
    with Client(server["base"], server["robot_key"]) as c:
        yield c


def wait_until(check, what: str, seconds: float = 5.0):
    """The tick index follows the store within a second; retry until it has."""
    deadline = time.monotonic() + seconds
    while True:
        value = check()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"never happened: {what}")
        time.sleep(0.05)
