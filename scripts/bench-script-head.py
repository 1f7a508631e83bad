#!/usr/bin/env python3
"""What the prelude sent with every script costs the JanusGraph server, and a CP read by an
earlier revision's scripts beside this checkout's, straight through JanusGraph's HTTP
endpoint, interleaved in one run.

  scripts/bench-script-head.py REV NAMESPACE [rounds=5] [http://127.0.0.1:8182]

REV is an earlier git revision (e.g. 42f7cd5~1, whose prelude held the write helpers too);
NAMESPACE one that `cargo bench --bench api` filled (it prints the name), whose first listed
CP is read. Each case runs 200 times per round after 30 unmeasured runs; the medians and 90th
percentiles are over all rounds. Python 3 standard library only.
"""
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "lib"))
from janusgraph_scripts import connect, source, with_prelude  # noqa: E402


def main():
    rev, ns = sys.argv[1], sys.argv[2]
    rounds = int(sys.argv[3]) if len(sys.argv) > 3 else 5
    conn = connect(sys.argv[4] if len(sys.argv) > 4 else None, timeout=60)

    def run(script, bindings):
        conn.request("POST", "/", json.dumps({"gremlin": script, "bindings": bindings}),
                     {"Content-Type": "application/json"})
        response = conn.getresponse()
        data = response.read()
        if response.status != 200:
            raise SystemExit(f"{response.status}: {data[:300]!r}")
        return json.loads(data)["result"]["data"]["@value"]

    # An indexed walk (the robot's `listed` edges), never a scan of the graph.
    cp = run("g.V().has('robot','ns',ns).outE('listed').limit(1).inV().values('cp_id')",
             {"ns": ns})[0]
    params = {"p": json.dumps({"ns": ns, "id": cp})}
    cases = {
        "'null'": "'null'",
        f"{rev}'s prelude, then 'null'": source("prelude.groovy", rev) + "\n'null'",
        "this prelude, then 'null'": source("prelude.groovy") + "\n'null'",
        f"{rev}'s cp_get": with_prelude("cp_get.groovy", rev),
        "this cp_get": with_prelude("cp_get.groovy"),
    }
    answers = {name: run(script, params) for name, script in cases.items()}
    if answers[f"{rev}'s cp_get"] != answers["this cp_get"]:
        raise SystemExit("the two cp_get scripts answered differently")
    times = {name: [] for name in cases}
    for _ in range(rounds):
        for name, script in cases.items():
            for _ in range(30):
                run(script, params)
            for _ in range(200):
                started = time.perf_counter()
                run(script, params)
                times[name].append((time.perf_counter() - started) * 1e3)
    print(f"namespace {ns}, CP {cp}, {rounds} rounds of 200")
    for name, ts in times.items():
        ts.sort()
        print(f"  {name:34s} p50 {ts[len(ts) // 2]:.3f} ms  p90 {ts[len(ts) * 9 // 10]:.3f} ms")


if __name__ == "__main__":
    main()
