#!/usr/bin/env bash
# HTTP tick-match load test: a release `cpmem serve` with the study's 209 CPs, loaded by
# wrk from a second process on loopback. Prints throughput and p50/p99/p99.9 for the
# stateless match and the episode match (with a decision), then the stateless match again
# while a training run is in progress.
#
#   scripts/bench-tick.sh [duration_s=20] [connections=12] [wrk_threads=1]
#
# 12 connections keep a 2-core machine (server and wrk together) saturated without queueing;
# more connections only add queueing delay to every request.
#
# Needs wrk (Debian: apt-get install wrk), curl and python3. CPMEM_BIN=path runs that binary
# instead of building the release one.
set -euo pipefail
cd "$(dirname "$0")/.."
duration="${1:-20}"
connections="${2:-12}"
threads="${3:-1}"
# shellcheck source=lib/serve.sh
source scripts/lib/serve.sh

command -v wrk >/dev/null || { echo "wrk is not installed (apt-get install wrk)" >&2; exit 1; }
# wrk is one client far over any per-key budget: limits off.
bin="$(cpmem_binary)"
serve_cpmem "$bin" CPMEM_LIMITS_ROBOT_RATE=0 CPMEM_LIMITS_KEY_RATE=0

robot="$(curl -fs -H "authorization: Bearer $admin" -H 'content-type: application/json' \
    -d '{"name":"bench","role":"robot"}' "$base/v1/keys" | python3 -c 'import json,sys; print(json.load(sys.stdin)["secret"])')"
curl -fs -H "authorization: Bearer $admin" -H 'content-type: application/json' \
    --data-binary @"${CPMEM_STUDY_DATA:-../shared/data/co-learning}/raw-data.json" "$base/v1/import" >/dev/null
episode="$(curl -fs -H "authorization: Bearer $robot" -H 'content-type: application/json' \
    -d '{"participant":"bench","round":1,"condition":"memory"}' "$base/v1/episodes" \
    | python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')"

# A MATRX-like tick: the rocks with the areas they are in, the human and the victim.
facts='[{"object":"Large rock","location":["Top of rock pile","Rock pile"]},
 {"object":"Large rock","location":["Bottom of rock pile","Rock pile"]},
 {"object":"Small rock","location":["On top of Large rock","Top of rock pile","Rock pile"]},
 {"object":"Small rock","location":["<Left> side of rock pile","Rock pile"]},
 {"object":"Brown rock","location":["Top of rock pile","Rock pile"]},
 {"object":"Small rock","location":"<Right> side of field"},
 {"object":"Large rock","location":"<Left> side of field"},
 {"actor":"Human","location":["<Left> side of field","Field"]},
 {"actor":"Victim","location":"Bottom of rock pile"},
 {"actor":"Robot","location":"<Right> side of rock pile"}]'
for _ in $(seq 100); do
    total="$(curl -fs -H "authorization: Bearer $robot" -H 'content-type: application/json' \
        -d "{\"facts\": $facts}" "$base/v1/match" | python3 -c 'import json,sys; print(json.load(sys.stdin)["total"])')"
    [ "$total" -gt 0 ] && break
    sleep 0.1
done
echo "tick facts make $total of 209 CPs hold"

run() {
    local name="$1" path="$2" body="$3"
    cat > "$work/tick.lua" <<LUA
wrk.method = "POST"
wrk.headers["content-type"] = "application/json"
wrk.headers["authorization"] = "Bearer $robot"
wrk.body = [[$body]]
done = function(summary, latency, requests)
  io.write(string.format("$name: %.0f req/s, %d requests, %d errors (status %d), p50 %.3f ms, p99 %.3f ms, p99.9 %.3f ms, max %.3f ms\n",
    summary.requests / (summary.duration / 1e6), summary.requests,
    summary.errors.connect + summary.errors.read + summary.errors.write + summary.errors.timeout, summary.errors.status,
    latency:percentile(50) / 1000, latency:percentile(99) / 1000, latency:percentile(99.9) / 1000, latency.max / 1000))
end
LUA
    wrk -t"$threads" -c"$connections" -d"${duration}s" -s "$work/tick.lua" "$base$path" | tail -n 1
}
# The machine's ceiling for this stack: GET /health (no key, no body, no JSON).
echo 'done = function(s, l, r) io.write(string.format("GET /health (baseline): %.0f req/s, p50 %.3f ms, p99 %.3f ms, p99.9 %.3f ms\n", s.requests / (s.duration / 1e6), l:percentile(50) / 1000, l:percentile(99) / 1000, l:percentile(99.9) / 1000)) end' > "$work/health.lua"
wrk -t"$threads" -c"$connections" -d"${duration}s" -s "$work/health.lua" "$base/health" | tail -n 1
small='[{"object":"Large rock","location":["Top of rock pile","Rock pile"]},
 {"actor":"Human","location":"<Left> side of field"},{"actor":"Victim","location":"Bottom of rock pile"}]'
run "POST /v1/match, 3 facts" "/v1/match" "{\"facts\": $small, \"limit\": 20}"
run "POST /v1/match, 10 facts" "/v1/match" "{\"facts\": $facts, \"limit\": 20}"
run "POST /v1/episodes/{id}/match + decision" "/v1/episodes/$episode/match" \
    "{\"facts\": $facts, \"limit\": 20, \"state\": {\"progress_quartile\": 2, \"contributed_more\": \"robot\", \"human_standing_still\": false}}"

# The same tick while a training run keeps the other core busy (issue: work off the request
# path). The run is long and cancelled afterwards; it needs the encoder model (cpmem model fetch).
run_id="$(curl -fs -H "authorization: Bearer $admin" -H 'content-type: application/json' \
    -d '{"epochs": 100000}' "$base/v1/training-runs" | python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')"
for _ in $(seq 600); do
    phase="$(curl -fs -H "authorization: Bearer $admin" "$base/v1/training-runs/$run_id" \
        | python3 -c 'import json,sys; print(json.load(sys.stdin)["progress"]["phase"])')"
    [ "$phase" = training ] && break
    sleep 0.1
done
echo "training run $run_id is $phase"
run "POST /v1/match during training" "/v1/match" "{\"facts\": $facts, \"limit\": 20}"
curl -fs -X POST -H "authorization: Bearer $admin" "$base/v1/training-runs/$run_id/cancel" >/dev/null
