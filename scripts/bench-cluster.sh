#!/usr/bin/env bash
# The cluster against single-node BerkeleyJE, side by side in one run: the study's import
# (209 CPs), GET /v1/cps/{id} and PATCH p50/p99 (sequential, one client), tick-match
# throughput through two replicas at once (cluster) or one (single node), and the memory of
# the whole set. Needs both servers up: scripts/janusgraph.sh start; scripts/cluster.sh start.
#
#   scripts/bench-cluster.sh [requests=200] [tick_seconds=15]
#
# Uses the binary at CPMEM_BIN (default target/release/cpmem, built if missing), wrk, curl
# and python3.
set -euo pipefail
cd "$(dirname "$0")/.."
requests="${1:-200}"
tick_secs="${2:-15}"
bin="${CPMEM_BIN:-${CARGO_TARGET_DIR:-target}/release/cpmem}"
[ -x "$bin" ] || cargo build --release --quiet --bin cpmem
command -v wrk >/dev/null || { echo "wrk is not installed (apt-get install wrk)" >&2; exit 1; }
study="${CPMEM_STUDY_DATA:-../shared/data/co-learning}/raw-data.json"
work="$(mktemp -d)"
pids=()
trap 'for p in "${pids[@]}"; do kill "$p" 2>/dev/null; done; wait 2>/dev/null; rm -rf "$work"' EXIT
admin="cpmem_$(python3 -c 'import secrets; print(secrets.token_urlsafe(32))')"

free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }

serve() { # url namespace replica: starts it, sets $base (not in a subshell: the pid must reach the trap)
  local port; port="$(free_port)"
  CPMEM_BIND="127.0.0.1:$port" CPMEM_DATA_DIR="$work/data-$3" CPMEM_STORE=janusgraph \
    CPMEM_JANUSGRAPH_URL="$1" CPMEM_JANUSGRAPH_NAMESPACE="$2" CPMEM_REPLICA_ID="$3" \
    CPMEM_ADMIN_KEY="$admin" CPMEM_LOG=warn CPMEM_REQUEST_TIMEOUT_SECS=600 \
    CPMEM_LIMITS_ROBOT_RATE=0 CPMEM_LIMITS_KEY_RATE=0 "$bin" serve >/dev/null 2>&1 &
  pids+=($!)
  for _ in $(seq 600); do curl -fs "http://127.0.0.1:$port/ready" >/dev/null && break; sleep 0.1; done
  base="http://127.0.0.1:$port"
}

percentiles() { # label: reads seconds, one per line
  python3 -c '
import sys
xs = sorted(float(l) * 1000 for l in sys.stdin if l.strip())
pick = lambda q: xs[min(len(xs) - 1, int(q * len(xs)))]
print(f"{sys.argv[1]}: n {len(xs)}, p50 {pick(0.5):.2f} ms, p99 {pick(0.99):.2f} ms, max {xs[-1]:.2f} ms")' "$1"
}

bench() { # name url replicas...
  local name="$1" url="$2"; shift 2
  local ns="bench-$(date +%s)-$RANDOM" bases=() r
  for r in "$@"; do serve "$url" "$ns" "$r"; bases+=("$base"); done
  local a="${bases[0]}"
  local t0; t0="$(date +%s.%N)"
  curl -fs -H "authorization: Bearer $admin" -H 'content-type: application/json' \
    --data-binary @"$study" "$a/v1/import" >/dev/null
  echo "$name: import of the study $(python3 -c "print(f'{$(date +%s.%N) - $t0:.1f}')") s"
  local id
  id="$(curl -fs -H "authorization: Bearer $admin" "$a/v1/cps?cp_num=40" \
    | python3 -c 'import json,sys; print(json.load(sys.stdin)["items"][0]["id"])')"
  for _ in $(seq "$requests"); do
    curl -fs -o /dev/null -w '%{time_total}\n' -H "authorization: Bearer $admin" "$a/v1/cps/$id"
  done | percentiles "$name: GET /v1/cps/{id}"
  local version=1 i
  for i in $(seq "$requests"); do
    curl -fs -o /dev/null -w '%{time_total}\n' -X PATCH -H "authorization: Bearer $admin" \
      -H 'content-type: application/json' -H "if-match: $version" \
      -d "{\"name\": \"renamed $i\"}" "$a/v1/cps/$id"
    version=$((version + 1))
  done | percentiles "$name: PATCH /v1/cps/{id}"
  local robot
  robot="$(curl -fs -H "authorization: Bearer $admin" -H 'content-type: application/json' \
    -d '{"name":"bench","role":"robot"}' "$a/v1/keys" | python3 -c 'import json,sys; print(json.load(sys.stdin)["secret"])')"
  cat > "$work/tick.lua" <<LUA
wrk.method = "POST"
wrk.headers["content-type"] = "application/json"
wrk.headers["authorization"] = "Bearer $robot"
wrk.body = [[{"facts": [{"object": "Large rock", "location": ["Top of rock pile", "Rock pile"]}, {"actor": "Human", "location": "<Left> side of field"}]}]]
done = function(s, l, r) io.write(string.format("%.0f %d\n", s.requests / (s.duration / 1e6), s.errors.status)) end
LUA
  local b out=()
  for b in "${bases[@]}"; do
    wrk -t1 -c6 -d"${tick_secs}s" -s "$work/tick.lua" "$b/v1/match" | tail -n 1 >"$work/wrk-$(basename "$b")" &
  done
  wait $(jobs -p | tail -n "${#bases[@]}") 2>/dev/null || true
  for b in "${bases[@]}"; do out+=("$(cat "$work/wrk-$(basename "$b")")"); done
  python3 -c '
import sys
rows = [l.split() for l in sys.argv[2:]]
print(f"{sys.argv[1]}: tick match through {len(rows)} replica(s) at once: {sum(float(r[0]) for r in rows):.0f} req/s in all, {sum(int(r[1]) for r in rows)} non-2xx")' "$name" "${out[@]}"
}

bench "BerkeleyJE (1 node)" "${CPMEM_JANUSGRAPH_URL:-ws://127.0.0.1:8182/gremlin}" single
bench "Cassandra (3 nodes, RF 3, QUORUM)" "${CPMEM_CLUSTER_URL:-ws://127.0.0.1:8184/gremlin}" a b
echo "memory (RSS, MiB) of every JVM and cpmem process now running:"
ps -eo rss=,args= | python3 -c '
import sys
total = 0.0
for line in sys.stdin:
    rss, args = line.strip().split(" ", 1)
    java = args.split()[0].rsplit("/", 1)[-1] == "java"  # not a wrapper naming the class
    if java and "CassandraDaemon" in args:
        what = "cassandra node"
    elif java and "JanusGraphServer" in args:
        what = "janusgraph (cluster)" if "/cluster/" in args else "janusgraph (BerkeleyJE)"
    elif args.split()[0].endswith("/cpmem") and " serve" in args:
        what = "cpmem replica"
    else:
        continue
    total += int(rss) / 1024
    print("  %s: %.0f" % (what, int(rss) / 1024))
print("  all: %.0f" % total)'
