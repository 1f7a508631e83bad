#!/usr/bin/env bash
# Memory soak: a release `cpmem serve` on loopback answers millions of tick matches while
# nobody scrapes /metrics, and its resident set size (VmRSS) is printed after a warm-up and
# after every round. Before the recorder's upkeep ran by itself, RSS grew by ~21 bytes a
# request (issue 11); the target is flat within 10% after warm-up.
#
#   scripts/soak-metrics.sh [requests=3000000] [max_seconds=240] [connections=12] [warmup_seconds=60]
#
# Bounded in both: it stops at `requests` requests or after `max_seconds` of load, whichever
# comes first (plus the warm-up). The warm-up lasts until the allocator's arenas and the
# recorder's buckets have reached their working size: after 10 s RSS is still climbing. Needs wrk (Debian: apt-get install wrk), curl, python3.
# CPMEM_BIN=path runs that binary instead of building the release one.
set -euo pipefail
cd "$(dirname "$0")/.."
requests="${1:-3000000}"
max_seconds="${2:-240}"
connections="${3:-12}"
warmup="${4:-60}"
round=20
# shellcheck source=lib/serve.sh
source scripts/lib/serve.sh

command -v wrk >/dev/null || { echo "wrk is not installed (apt-get install wrk)" >&2; exit 1; }
# Limits off: one robot key far over its budget would measure 429s, not matches.
bin="$(cpmem_binary)"
serve_cpmem "$bin" CPMEM_LIMITS_ROBOT_RATE=0 CPMEM_LIMITS_KEY_RATE=0

robot="$(curl -fs -H "authorization: Bearer $admin" -H 'content-type: application/json' \
    -d '{"name":"soak","role":"robot"}' "$base/v1/keys" | python3 -c 'import json,sys; print(json.load(sys.stdin)["secret"])')"
study="${CPMEM_STUDY_DATA:-../shared/data/co-learning}/raw-data.json"
curl -fs -H "authorization: Bearer $admin" -H 'content-type: application/json' \
    --data-binary @"$study" "$base/v1/import" >/dev/null

rss_mib() { awk '/^VmRSS:/ { printf "%.1f", $2 / 1024 }' "/proc/$server/status"; }

# A small MATRX-like tick; each round prints its request count on the last line.
cat > "$work/tick.lua" <<LUA
wrk.method = "POST"
wrk.headers["content-type"] = "application/json"
wrk.headers["authorization"] = "Bearer $robot"
wrk.body = [[{"facts": [{"object":"Large rock","location":["Top of rock pile","Rock pile"]},
 {"actor":"Human","location":"<Left> side of field"},{"actor":"Victim","location":"Bottom of rock pile"}], "limit": 20}]]
done = function(summary, latency, requests)
  io.write(string.format("%d %d\n", summary.requests, summary.errors.status))
end
LUA
load() { wrk -t1 -c"$connections" -d"${1}s" -s "$work/tick.lua" "$base/v1/match" | tail -n 1; }

echo "start: RSS $(rss_mib) MiB"
read -r warm _ <<<"$(load "$warmup")"
baseline="$(rss_mib)"
echo "after a ${warmup} s warm-up ($warm requests): RSS $baseline MiB"
total=0
started=$SECONDS
while (( total < requests && SECONDS - started < max_seconds )); do
    read -r n errors <<<"$(load "$round")"
    total=$(( total + n ))
    echo "$total requests: RSS $(rss_mib) MiB (non-2xx in this round: $errors)"
done
final="$(rss_mib)"
python3 - "$baseline" "$final" "$total" "$(( SECONDS - started ))" <<'PY'
import sys
base, final, total, secs = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
change = (final - base) / base * 100
print(f"unscraped soak: {total} requests in {secs} s after warm-up; RSS {base:.1f} -> {final:.1f} MiB "
      f"({change:+.1f}%, {(final - base) * 1048576 / max(total, 1):.2f} bytes/request); target: within 10%")
PY
