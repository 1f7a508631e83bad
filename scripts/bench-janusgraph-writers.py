#!/usr/bin/env python3
"""Concurrent writers on one JanusGraph, straight through its HTTP endpoint with cpmem's own
scripts (each request one transaction, as over WebSocket): why CP writes are queued in the
process and writes of vertices of their own are not (src/store/janusgraph/gremlin.rs).

  scripts/bench-janusgraph-writers.py [http://127.0.0.1:8182]

1. audit appends (only new vertices), 400 by 1 writer, then by 4 at once;
2. CP status changes (each raises the namespace's change counter), 1 writer, then 4 at once
   on 4 CPs. A refusal is a write the server gave up on (a lock that timed out); cpmem would
   re-run it.

Python 3 standard library only; each run uses a fresh namespace.
"""
import http.client
import json
import sys
import threading
import time
import urllib.parse
import uuid
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parent.parent / "src/store/janusgraph/scripts"
PRELUDE = (SCRIPTS / "prelude.groovy").read_text()
URL = urllib.parse.urlsplit(sys.argv[1] if len(sys.argv) > 1 else "http://127.0.0.1:8182")


def script(name):
    return PRELUDE + "\n" + (SCRIPTS / name).read_text()


def post(conn, text, params):
    body = json.dumps({"gremlin": text, "bindings": {"p": json.dumps(params)}})
    conn.request("POST", "/", body, {"Content-Type": "application/json"})
    response = conn.getresponse()
    data = response.read()
    return response.status, data


def connect():
    return http.client.HTTPConnection(URL.hostname, URL.port or 8182, timeout=120)


def run(writers, per_writer, write_one):
    """Runs `writers` threads of `per_writer` writes; prints the rate and the refusals."""
    results = []

    def worker(k):
        conn = connect()
        done = refused = 0
        reasons = set()
        for i in range(per_writer):
            status, data = write_one(conn, k, i)
            if status == 200:
                done += 1
            else:
                refused += 1
                reasons.add(json.loads(data).get("message", "")[:60])
        results.append((done, refused, reasons))

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(writers)]
    started = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    seconds = time.perf_counter() - started
    done = sum(r[0] for r in results)
    refused = sum(r[1] for r in results)
    reasons = sorted(set().union(*(r[2] for r in results)))
    print(f"  {writers} writer(s): {done} written, {refused} refused in {seconds:.2f} s "
          f"= {done / seconds:.0f}/s" + (f"  ({reasons[0]}...)" if reasons else ""))


def audit_entry(target):
    return {"audit_id": str(uuid.uuid4()), "at_us": int(time.time() * 1e6), "actor": "bench",
            "role": "operator", "action": "cp.status", "target": target}


def main():
    append = script("audit_append.groovy")
    ns = "bench-writers-" + uuid.uuid4().hex[:8]
    print("audit appends (new vertices only):")
    for writers in (1, 4):
        run(writers, 400 // writers,
            lambda conn, k, i: post(conn, append, {"ns": ns, "entry": audit_entry("x")}))

    status = script("cp_status.groovy")
    ns = "bench-writers-" + uuid.uuid4().hex[:8]
    ids = [str(uuid.uuid4()) for _ in range(4)]
    # Bare CP vertices: all a status change reads and writes.
    make = PRELUDE + """
d.ids.each { id -> graph.addVertex(T.label, 'cp', 'ns', ns, 'cp_id', id, 'status', 'active',
  'version', 1L, 'created_us', 1L, 'updated_us', 1L, 'change_seq', 0L, 'name', id, 'content', '{}') }
answer(true)"""
    code, data = post(connect(), make, {"ns": ns, "ids": ids})
    assert code == 200, data[:300]

    def change(conn, k, i):
        return post(conn, status, {"ns": ns, "id": ids[k], "reason": "bench", "updated_us": 2,
                                   "status": "disabled" if i % 2 == 0 else "active",
                                   "audit": audit_entry(ids[k])})

    print("CP status changes (each raises the change counter):")
    run(1, 100, change)
    run(4, 10, change)


if __name__ == "__main__":
    main()
