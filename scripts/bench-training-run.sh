#!/usr/bin/env bash
# A whole default training run over HTTP: a release `cpmem serve` (embedded store) with the
# study's 209 CPs, `POST /v1/training-runs {}` (encode, the seeded trainings, clustering,
# consensus, plots, store), polled every 20 ms until it ends. Prints, per run, the wall time
# from the request to the first poll that saw it end, the server's own started → finished
# time, and the run's encoding and per-training times.
#
#   scripts/bench-training-run.sh [runs=3]
#
# CPMEM_BIN names a cpmem binary to run instead of building this tree's release build (to
# run two builds side by side); CPMEM_BENCH_RUN_BODY the run's request body (default `{}`, the
# recipe; e.g. `{"runs": 1}` for one training).
# The first run encodes the study's sentences cold (the text cache is empty); later runs find
# them in the cache, as a retraining does. Needs curl and python3.
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-3}"
# shellcheck source=lib/serve.sh
source scripts/lib/serve.sh

bin="$(cpmem_binary)"
serve_cpmem "$bin"

curl -fs -H "authorization: Bearer $admin" -H 'content-type: application/json' \
    --data-binary @"${CPMEM_STUDY_DATA:-../shared/data/co-learning}/raw-data.json" "$base/v1/import" >/dev/null

for i in $(seq "$runs"); do
    BODY="${CPMEM_BENCH_RUN_BODY:-{\}}" BASE="$base" KEY="$admin" RUN="$i" python3 - <<'PY'
import json, os, time, urllib.request
from datetime import datetime

base, key = os.environ["BASE"], os.environ["KEY"]

def call(method, path, body=None):
    req = urllib.request.Request(base + path, method=method,
                                 data=None if body is None else json.dumps(body).encode(),
                                 headers={"authorization": f"Bearer {key}",
                                          "content-type": "application/json"})
    with urllib.request.urlopen(req) as r:
        return json.load(r)

start = time.perf_counter()
run = call("POST", "/v1/training-runs", json.loads(os.environ["BODY"]))
while run["status"] in ("queued", "running"):
    time.sleep(0.02)
    run = call("GET", f"/v1/training-runs/{run['id']}")
wall = time.perf_counter() - start
if run["status"] != "succeeded":
    raise SystemExit(f"run {run['id']} ended {run['status']}: {run.get('reason')}")
at = lambda s: datetime.fromisoformat(s.replace("Z", "+00:00"))
server = (at(run["finished_at"]) - at(run["started_at"])).total_seconds()
result = run["result"]
trainings = [round(t["train_seconds"], 3) for t in result.get("trainings", [])]
# The epoch from which each training ran on two cores ("-": one throughout).
two = [f'{t.get("two_threads_from") or "-"}{"/alone " + str(t["alone_from"]) if t.get("alone_from") else ""}' for t in result.get("trainings", [])]
print(f"run {os.environ['RUN']}: {wall:.3f} s wall, {server:.3f} s on the server "
      f"(encode {result.get('prepare_seconds', float('nan')):.3f} s, "
      f"{len(trainings)} trainings {trainings} s, on two cores from epoch {two})")
PY
done
