#!/usr/bin/env bash
# The robot's view of cpmem's speed in the MATRX test world (numbers, not assertions):
# starts `cpmem serve` (dev profile, which builds cpmem at opt-level 2; pass --release for
# a release build) with the study's CPs, then runs tests/matrx/bench.py in the MATRX venv
# that scripts/matrx-test.sh makes.
#
#   scripts/bench-matrx.sh [--release] [bench.py options: --ticks 2000 --tick-duration 0.05 --gc-freeze]
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-target}"
profile=debug
if [ "${1:-}" = "--release" ]; then
    profile=release
    shift
    cargo build --release --quiet --bin cpmem
else
    cargo build --quiet --bin cpmem
fi
venv="$target/matrx-venv"
if [ ! -x "$venv/bin/python" ]; then
    echo "no MATRX venv at $venv: run scripts/matrx-test.sh once first" >&2
    exit 1
fi
"$venv/bin/python" -m pip install --quiet "./clients/python"

work="$(mktemp -d)"
port="$("$venv/bin/python" -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')"
admin="cpmem_$("$venv/bin/python" -c 'import secrets; print(secrets.token_urlsafe(32))')"
CPMEM_BIND="127.0.0.1:$port" CPMEM_DATA_DIR="$work/data" CPMEM_ADMIN_KEY="$admin" CPMEM_LOG=warn \
    "$target/$profile/cpmem" serve &
server=$!
trap 'kill $server 2>/dev/null; wait $server 2>/dev/null; rm -rf "$work"' EXIT
for _ in $(seq 1 100); do
    curl -fsS "http://127.0.0.1:$port/health" >/dev/null 2>&1 && break
    sleep 0.1
done
"$venv/bin/python" tests/matrx/bench.py --base "http://127.0.0.1:$port" --admin-key "$admin" "$@"
