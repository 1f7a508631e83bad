# shellcheck shell=bash
# Sourced by the scripts that measure a release cpmem on loopback (bench-tick.sh,
# bench-training-run.sh, soak-metrics.sh).
#
#   bin="$(cpmem_binary)"
#   serve_cpmem "$bin" [NAME=VALUE ...]
#
# `cpmem_binary` prints $CPMEM_BIN, or builds this tree's release binary and prints its path
# (assign it, as above: `set -e` does not see a failed build inside a command's argument).
# `serve_cpmem` runs `BIN serve` on a free loopback port with a fresh data dir, a fresh admin
# key and the given settings in its environment, and waits until /health answers. It sets
# `work` (a temporary dir), `admin` (the admin key), `base` (the URL) and `server` (the PID);
# on exit the server stops and `work` is removed.

cpmem_binary() {
  if [[ -n "${CPMEM_BIN:-}" ]]; then
    echo "$CPMEM_BIN"
    return
  fi
  cargo build --release --quiet --bin cpmem >&2
  echo "${CARGO_TARGET_DIR:-target}/release/cpmem"
}

serve_cpmem() {
  local bin=$1 port
  shift
  work="$(mktemp -d)"
  port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')"
  admin="cpmem_$(python3 -c 'import secrets; print(secrets.token_urlsafe(32))')"
  env CPMEM_BIND="127.0.0.1:$port" CPMEM_DATA_DIR="$work/data" CPMEM_ADMIN_KEY="$admin" \
    CPMEM_LOG=warn "$@" "$bin" serve &
  server=$!
  trap 'kill $server 2>/dev/null; wait $server 2>/dev/null; rm -rf "$work"' EXIT
  base="http://127.0.0.1:$port"
  for _ in $(seq 100); do
    curl -fs "$base/health" >/dev/null && return 0
    sleep 0.1
  done
  echo "cpmem did not answer /health within 10 s" >&2
  return 1
}
