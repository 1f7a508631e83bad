#!/usr/bin/env bash
# Contract fuzzing: schemathesis generates requests from openapi.yaml and sends them to a live
# cpmem (embedded store, the study's CPs imported) on a free loopback port. The run fails on
# any 5xx, any answer that does not match its documented schema, any status the spec does
# not list for the operation, any valid request (by the spec) refused with a 4xx, and any
# invalid one accepted. Where the spec cannot say what the server checks, the config below
# turns one check off for one operation, with the reason.
#
#   scripts/schemathesis.sh [examples_per_operation=25]
#
# 34 operations: the default makes about 3,000 cases, in about a minute here.
# Needs python3 (with venv) and curl; schemathesis is installed with pip into a venv
# under the target dir on first use.
set -euo pipefail
cd "$(dirname "$0")/.."
examples="${1:-25}"
target="${CARGO_TARGET_DIR:-target}"
study="${CPMEM_STUDY_DATA:-../shared/data/co-learning}/raw-data.json"
[ -f "$study" ] || { echo "schemathesis.sh: no study file at $study" >&2; exit 1; }

venv="$target/schemathesis-venv"
if [ ! -x "$venv/bin/schemathesis" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet 'schemathesis==4.32.5'
fi

cargo build --quiet --bin cpmem
bin="$target/debug/cpmem"
work="$(mktemp -d)"
port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')"
admin="cpmem_$(python3 -c 'import secrets; print(secrets.token_urlsafe(32))')"
# Training runs need the encoders (without one POST /v1/training-runs is rightly a 503).
"$bin" model fetch >/dev/null
"$bin" model fetch --model mpnet >/dev/null
# The fuzzer is one client far over any per-key budget: limits off. One training run at a
# time (others are refused with 409), so the runs it starts do not pile up.
CPMEM_BIND="127.0.0.1:$port" CPMEM_DATA_DIR="$work/data" CPMEM_ADMIN_KEY="$admin" CPMEM_LOG=warn \
    CPMEM_LIMITS_ROBOT_RATE=0 CPMEM_LIMITS_KEY_RATE=0 CPMEM_LIMITS_AUTH_FAILURES_PER_MIN=0 \
    CPMEM_TRAINING_WHEN_BUSY=reject \
    "$bin" serve > "$work/server.log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null; wait $server 2>/dev/null; rm -rf "$work"' EXIT
base="http://127.0.0.1:$port"
for _ in $(seq 200); do curl -fs "$base/health" >/dev/null && break; sleep 0.1; done

api() { curl -fsS -H "authorization: Bearer $admin" -H 'content-type: application/json' "$@"; }
api --data-binary @"$study" "$base/v1/import" >/dev/null
# The fuzzer's own admin key, and another key for DELETE /v1/keys/{id} to revoke, so that
# the run never revokes the key it uses.
fuzz_key="$(api -d '{"name":"schemathesis","role":"admin"}' "$base/v1/keys" \
    | python3 -c 'import json,sys; print(json.load(sys.stdin)["secret"])')"
export CPMEM_FUZZ_VICTIM_KEY="$(api -d '{"name":"fuzz-victim","role":"robot"}' "$base/v1/keys" \
    | python3 -c 'import json,sys; print(json.load(sys.stdin)["key"]["id"])')"
cat > "$work/schemathesis.toml" <<'TOML'
# The checks, named here rather than with --checks: a check named on the command line would
# override the per-operation exceptions below.
[checks]
enabled = false
not_a_server_error.enabled = true
status_code_conformance.enabled = true
response_schema_conformance.enabled = true
positive_data_acceptance.enabled = true
negative_data_rejection.enabled = true

[[operations]]
include-name = "DELETE /v1/keys/{id}"
parameters = { "path.id" = "${CPMEM_FUZZ_VICTIM_KEY}" }

# An import skips the items it cannot read and reports them; refusing the whole file for one
# bad CP would lose the rest.
[[operations]]
include-name = "POST /v1/import"
checks.negative_data_rejection.enabled = false

# A CSV body: its columns and their values are beyond what a schema of `text/csv` can say.
[[operations]]
include-name = "POST /v1/import-outcomes"
checks.positive_data_acceptance.enabled = false

# A CP in the box format or the editor's message is checked past its shape: a box needs an
# object or location, an action's placeholders must be filled by its box. No schema says it.
[[operations]]
include-name = "POST /v1/cps"
checks.positive_data_acceptance.enabled = false

[[operations]]
include-name = "POST /v1/episodes/{id}/cps"
checks.positive_data_acceptance.enabled = false

# A CP named in a tick or a reward must be in the episode's memory (a name, cp_num or id):
# names the fuzzer makes up are rightly a 422.
[[operations]]
include-name = "POST /v1/episodes/{id}/match"
checks.positive_data_acceptance.enabled = false

[[operations]]
include-name = "POST /v1/episodes/{id}/reward"
checks.positive_data_acceptance.enabled = false

# A cursor is opaque: only one this service handed out reads, and made-up ones are rightly a
# 422 (tests/api/validation.rs checks them). The fuzzer asks for first pages.
[[operations]]
include-name = "GET /v1/cps"
parameters = { "query.cursor" = "" }

[[operations]]
include-name = "GET /v1/training-runs"
parameters = { "query.cursor" = "" }

# The same, and `to` must come after `from`: a rule between two parameters no schema states.
[[operations]]
include-name = "GET /v1/audit"
parameters = { "query.cursor" = "" }
checks.positive_data_acceptance.enabled = false

# If-Match must carry the CP's current version: any other is rightly a 412.
[[operations]]
include-name = "PATCH /v1/cps/{id}"
checks.positive_data_acceptance.enabled = false

# Pins must name CPs that exist and are active: random UUIDs are rightly a 422.
[[operations]]
include-name = "PUT /v1/preload"
checks.positive_data_acceptance.enabled = false
TOML

# One worker: with two, hypothesis's ast.parse raced under Python 3.11 ("SystemError: AST
# constructor recursion depth mismatch", a CPython bug), an error of the tool, not of cpmem.
status=0
"$venv/bin/schemathesis" --config-file "$work/schemathesis.toml" run openapi.yaml \
    --url "$base" \
    --header "Authorization: Bearer $fuzz_key" \
    --phases examples,coverage,fuzzing \
    --max-examples "$examples" --seed 1 --workers 1 \
    --request-timeout 30 --no-color || status=$?
if [ "$status" -ne 0 ]; then
    echo "schemathesis.sh: contract mismatches (above); the server's log:" >&2
    tail -n 50 "$work/server.log" >&2
fi
exit "$status"
