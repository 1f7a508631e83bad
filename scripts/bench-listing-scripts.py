#!/usr/bin/env python3
"""The CP listing script of an earlier revision beside this checkout's, on one namespace's
data, straight through JanusGraph's HTTP endpoint: what the `listed` edges (migration 0008)
changed, in one run on the same data.

  scripts/bench-listing-scripts.py REV NAMESPACE [repeats=5] [http://127.0.0.1:8182]

REV is an earlier git revision (e.g. 9b46360~1, whose scripts read the cp vertices, or
f58b377, whose counts walk the edges); NAMESPACE one that `cargo bench --bench api` filled
(it prints the name). Each case runs both scripts
`repeats` times and prints their medians, and whether they answered the same.
Python 3 standard library only.
"""
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "lib"))
from janusgraph_scripts import connect, with_prelude  # noqa: E402


def main():
    rev, ns = sys.argv[1], sys.argv[2]
    repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 5
    conn = connect(sys.argv[4] if len(sys.argv) > 4 else None, timeout=300)

    def run(script, params):
        body = json.dumps({"gremlin": script, "bindings": {"p": json.dumps(dict(params, ns=ns))}})
        started = time.perf_counter()
        conn.request("POST", "/", body, {"Content-Type": "application/json"})
        response = conn.getresponse()
        data = response.read()
        seconds = time.perf_counter() - started
        if response.status != 200:
            message = json.loads(data).get("message", "")
            if "evaluationTimeout" in message:
                return seconds, None  # over the server's own limit (30 s here)
            raise SystemExit(f"{response.status}: {data[:300]!r}")
        return seconds, json.loads(json.loads(data)["result"]["data"]["@value"][0])

    here = with_prelude("cp_list.groovy")
    then = with_prelude("cp_list.groovy", rev)
    _, count = run(here, {"count": True})
    print(f"namespace {ns}: {count} CPs")
    # A cursor 50,000 CPs in, by this checkout's script (both order the same way).
    _, rows = run(here, {"limit": 500})
    for _ in range(99):
        last = rows[-1]
        _, rows = run(here, {"limit": 500, "after_key": last["created_us"],
                             "after_id": last["cp_id"]})
    deep = {"after_key": rows[-1]["created_us"], "after_id": rows[-1]["cp_id"]}
    cases = [("first page of 100", {"limit": 101}),
             ("page after 50,000", dict(deep, limit=101)),
             ("status=active", {"limit": 101, "status": "active"}),
             ("status=disabled", {"limit": 101, "status": "disabled"}),
             ("participant=p3", {"limit": 101, "participant": "p3"}),
             ("round=2", {"limit": 101, "round": 2}),
             ("count, all", {"count": True}),
             ("count, status=active", {"count": True, "status": "active"}),
             ("count, status=disabled", {"count": True, "status": "disabled"}),
             ("count, participant=p3", {"count": True, "participant": "p3"})]
    for name, params in cases:
        line, answers = [f"{name:>22}"], []
        for label, script in ((rev, then), ("this", here)):
            times = []
            for _ in range(repeats):
                seconds, answer = run(script, params)
                times.append(seconds * 1e3)
                if answer is None:
                    break
            answers.append(answer)
            if answer is None:
                line.append(f"{label} over the server's time limit after {times[-1]:.0f} ms")
                continue
            times.sort()
            line.append(f"{label} {times[len(times) // 2]:.1f} ms ({times[0]:.1f}-{times[-1]:.1f})")
        if None in answers:
            line.append("nothing to compare")
        else:
            line.append("same answer" if answers[0] == answers[1] else "ANSWERS DIFFER")
        print(" | ".join(line))


if __name__ == "__main__":
    main()
