#!/usr/bin/env bash
# The Python client's tests against a live cpmem: builds the binary, installs the client
# with pytest into a virtual environment under target/, and runs pytest (the tests start
# `cpmem serve` themselves from CPMEM_BIN on a free port).
set -euo pipefail
cd "$(dirname "$0")/.."

target="${CARGO_TARGET_DIR:-target}"
cargo build --quiet --bin cpmem
venv="$target/python-client-venv"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet "./clients/python[test]"
CPMEM_BIN="$(cd "$target" && pwd)/debug/cpmem" "$venv/bin/python" -m pytest -q clients/python/tests "$@"
