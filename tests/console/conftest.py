"""Starts a real `cpmem serve` (CPMEM_BIN) on a free port with a fresh data directory and
the 209 study CPs, and a headless Chromium driven over WebDriver (Debian's chromium and
chromium-driver; scripts/console-test.sh installs them).

Nothing is skipped: without the binary, the browser or the driver the tests fail."""

from __future__ import annotations

import base64
import json
import os
import secrets
import socket
import subprocess
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.common.exceptions import StaleElementReferenceException
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

REPO = Path(__file__).resolve().parents[2]
STUDY_FILE = REPO.parent / "shared" / "data" / "co-learning" / "raw-data.json"
SCREENSHOTS = Path(os.environ.get("CONSOLE_SCREENSHOTS", REPO / "target" / "console-screenshots"))
XSS_NAME = "<img src=x onerror=alert(1)>"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _parse(raw: bytes, headers):
    if raw and "json" in (headers.get("Content-Type") or ""):
        return json.loads(raw)
    return raw or None


class Http:
    """A small JSON client for the API, to set up data and check what the console did."""

    def __init__(self, base: str, key: str | None):
        self.base, self.key = base, key

    def call(self, method: str, path: str, body=None, headers=None):
        data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
        req = urllib.request.Request(self.base + path, data=data, method=method)
        if self.key:
            req.add_header("Authorization", f"Bearer {self.key}")
        if data is not None:
            req.add_header("Content-Type", "application/json")
        for name, value in (headers or {}).items():
            req.add_header(name, value)
        try:
            with urllib.request.urlopen(req, timeout=30) as resp:
                return resp.status, _parse(resp.read(), resp.headers), resp.headers
        except urllib.error.HTTPError as err:
            return err.code, _parse(err.read(), err.headers), err.headers

    def ok(self, method: str, path: str, body=None):
        status, answer, _ = self.call(method, path, body)
        assert 200 <= status < 300, f"{method} {path}: {status} {answer}"
        return answer


@pytest.fixture(scope="session")
def server():
    binary = os.environ.get("CPMEM_BIN")
    assert binary and Path(binary).is_file(), \
        f"CPMEM_BIN must name a built cpmem binary (got {binary!r}); run scripts/console-test.sh"
    assert STUDY_FILE.is_file(), f"the study data is missing: {STUDY_FILE}"
    port = _free_port()
    admin_key = "cpmem_" + secrets.token_urlsafe(32)
    data = tempfile.TemporaryDirectory()
    env = dict(os.environ, CPMEM_BIND=f"127.0.0.1:{port}", CPMEM_DATA_DIR=data.name,
               CPMEM_ADMIN_KEY=admin_key, CPMEM_LOG="warn",
               CPMEM_MODEL_DIR=os.environ.get("CPMEM_MODEL_DIR", str(REPO / "models" / "all-MiniLM-L6-v2")))
    proc = subprocess.Popen([binary, "serve"], env=env)
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            with urllib.request.urlopen(f"{base}/health", timeout=1) as resp:
                if resp.status == 200:
                    break
        except OSError:
            pass
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"cpmem serve did not come up on {base} (exit {proc.poll()})")
        time.sleep(0.1)
    admin = Http(base, admin_key)
    keys = {role: admin.ok("POST", "/v1/keys", {"name": f"console-{role}", "role": role})["secret"]
            for role in ("robot", "operator")}
    summary = admin.ok("POST", "/v1/import", STUDY_FILE.read_bytes())
    robot = Http(base, keys["robot"])
    xss = robot.ok("POST", "/v1/cps", {
        "name": XSS_NAME, "participant": "9999", "round": 1,
        "situation": [{"object": XSS_NAME, "location": "<script>alert(2)</script>"}],
        "steps": [{"human": None, "robot": {"action": "Pick up <object> in <location>",
                                             "object": XSS_NAME, "location": "Top of rock pile"}}],
    })
    yield {"base": base, "admin_key": admin_key, "operator_key": keys["operator"],
           "robot_key": keys["robot"], "admin": admin, "robot": robot,
           "operator": Http(base, keys["operator"]), "imported": summary, "xss": xss}
    proc.terminate()
    proc.wait(timeout=10)
    data.cleanup()


def _chrome() -> webdriver.Chrome:
    options = webdriver.ChromeOptions()
    options.binary_location = os.environ.get("CHROMIUM_BIN", "/usr/bin/chromium")
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1366,900",
                "--disable-gpu", "--no-first-run", "--disable-extensions"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    service = Service(executable_path=os.environ.get("CHROMEDRIVER_BIN", "/usr/bin/chromedriver"))
    return webdriver.Chrome(options=options, service=service)


@pytest.fixture(scope="session")
def browser():
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    driver = _chrome()
    driver.implicitly_wait(0)
    yield driver
    driver.quit()


class Console:
    """Finds controls by their accessible names (label text, button text), not by layout."""

    def __init__(self, driver, base: str):
        self.d, self.base = driver, base

    def wait(self, check, what: str, seconds: float = 10):
        return WebDriverWait(self.d, seconds, poll_frequency=0.05,
                             ignored_exceptions=[StaleElementReferenceException]).until(
            lambda d: check(), message=f"timed out waiting for {what}")

    def open(self, path: str):
        self.d.get(self.base + path)

    def field(self, label: str):
        lab = self.wait(lambda: self._one(f"//label[normalize-space(text())='{label}']"), f"field {label!r}")
        return self.d.find_element(By.ID, lab.get_attribute("for"))

    def button(self, text: str):
        return self.wait(lambda: self._one(f"//button[normalize-space()='{text}']"), f"button {text!r}")

    def link(self, text: str):
        return self.wait(lambda: self._one(f"//a[normalize-space()='{text}']"), f"link {text!r}")

    def text_of(self, css: str) -> str:
        return self.wait(lambda: (self._css(css) or [None])[0], css).text

    def _one(self, xpath):
        found = [e for e in self.d.find_elements(By.XPATH, xpath) if e.is_displayed()]
        return found[0] if found else None

    def _css(self, css):
        return self.d.find_elements(By.CSS_SELECTOR, css)

    def rows(self, css: str = "#cp-results tbody tr"):
        return self._css(css)

    def sign_in(self, key: str, path: str = "/console/"):
        self.open(path)
        box = self.field("API key")
        box.clear()
        box.send_keys(key)
        self.button("Sign in").click()

    def signed_in(self):
        self.wait(lambda: self._one("//button[normalize-space()='Sign out']"), "the Sign out button")

    def shot(self, name: str, width: int = 1366):
        """The whole page, not just what the window shows."""
        height = self.d.execute_script("return document.documentElement.scrollHeight")
        shot = self.d.execute_cdp_cmd("Page.captureScreenshot", {
            "format": "png", "captureBeyondViewport": True,
            "clip": {"x": 0, "y": 0, "width": width, "height": min(height, 5000), "scale": 1}})
        (SCREENSHOTS / f"{name}.png").write_bytes(base64.b64decode(shot["data"]))

    def errors(self):
        """Console errors the page logged (a CSP violation shows up here)."""
        return [e for e in self.d.get_log("browser") if e["level"] == "SEVERE"]


@pytest.fixture(scope="session")
def console(browser, server):
    return Console(browser, server["base"])
