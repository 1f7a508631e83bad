#!/usr/bin/env bash
# Makes target/st-venv, the sentence-transformers interpreter `cargo bench --bench encoder`
# runs side by side with the Rust encoder (CPMEM_ST_PYTHON names another one). PyPI's torch
# brings its CUDA libraries: about 6 GB.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${CARGO_TARGET_DIR:-target}/st-venv"
python3 -m venv "$venv"
"$venv/bin/pip" install -q "sentence-transformers==6.3.0" "torch==2.15.0"
echo "$venv/bin/python"
