#!/usr/bin/env bash
# The whole test suite, as the README's test command and .ci/run run it. It fetches and
# starts what the tests need itself (the encoder's weights, a JanusGraph server), so a fresh
# clone needs nothing else.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n== %s\n' "$*"; }

step "model weights (cpmem model fetch: a no-op when present)"
cargo run --quiet -- model fetch

step "cargo test (embedded store)"
# (benches are not run here: `cargo bench` runs them; clippy --all-targets compiles them)
cargo test --lib --bins --tests --no-fail-fast
cargo test --doc

step "Python client against a live cpmem"
scripts/python-client-test.sh
