"""cpmem's Gremlin scripts as the service sends them, from this checkout or an earlier git
revision, and a connection to JanusGraph's HTTP endpoint: shared by the bench scripts that
time the scripts straight against the server. Python 3 standard library only."""
import http.client
import subprocess
import urllib.parse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = "src/store/janusgraph/scripts"


def source(name, rev=None):
    """A script file's text, from this checkout or from revision `rev`."""
    if rev is None:
        return (ROOT / SCRIPTS / name).read_text()
    return subprocess.run(["git", "show", f"{rev}:{SCRIPTS}/{name}"], cwd=ROOT, check=True,
                          capture_output=True, text=True).stdout


def with_prelude(name, rev=None):
    """`name` behind the prelude, as the service sends a script that calls no write helper."""
    return source("prelude.groovy", rev) + "\n" + source(name, rev)


def connect(url, timeout):
    """An HTTP connection to JanusGraph at `url` (None: http://127.0.0.1:8182)."""
    parts = urllib.parse.urlsplit(url or "http://127.0.0.1:8182")
    return http.client.HTTPConnection(parts.hostname, parts.port or 8182, timeout=timeout)
