#!/usr/bin/env bash
# The robot in a real MATRX 2.3.3 world against a live cpmem: builds the binary, makes a
# virtual environment under target/ with matrx==2.3.3 and the Python client, and runs
# tests/matrx (the tests start `cpmem serve` themselves from CPMEM_BIN on a free port).
# MATRX 2.3.3 runs on Python 3.10 and 3.11: the default python3 if it is one of those,
# else pyenv's. Under CI=true a missing piece fails the tests; it never skips them.
set -euo pipefail
cd "$(dirname "$0")/.."

target="${CARGO_TARGET_DIR:-target}"
cargo build --quiet --bin cpmem

python=""
for candidate in python3 python3.11 python3.10; do
    if command -v "$candidate" >/dev/null &&
        "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] not in ((3, 10), (3, 11)))'; then
        python="$candidate"
        break
    fi
done
if [ -z "$python" ] && command -v pyenv >/dev/null; then
    for version in 3.11 3.10; do
        prefix="$(pyenv prefix "$version" 2>/dev/null || true)"
        if [ -n "$prefix" ] && [ -x "$prefix/bin/python3" ]; then
            python="$prefix/bin/python3"
            break
        fi
    done
fi
if [ -z "$python" ]; then
    echo "matrx-test: MATRX 2.3.3 needs Python 3.10 or 3.11, and neither was found" >&2
    exit 1
fi

venv="$target/matrx-venv"
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet "matrx==2.3.3" "./clients/python[test]"
CPMEM_BIN="$(cd "$target" && pwd)/debug/cpmem" "$venv/bin/python" -m pytest -q -p no:cacheprovider tests/matrx "$@"
