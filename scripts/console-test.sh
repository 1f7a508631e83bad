#!/usr/bin/env bash
# The operator console in a real browser: installs Debian's chromium and chromium-driver
# when missing, builds cpmem, puts selenium and pytest into a virtual environment under
# target/, and runs tests/console (which start `cpmem serve` with the 209 study CPs
# themselves). Screenshots land in target/console-screenshots/. `--measure` prints the
# console's timings instead (tests/console/measure.py).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v chromium >/dev/null || ! command -v chromedriver >/dev/null; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver
fi

target="${CARGO_TARGET_DIR:-target}"
cargo build --quiet --bin cpmem
# The training scenario needs the encoder's weights (a no-op when present).
"$target/debug/cpmem" model fetch
venv="$target/console-venv"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet "selenium>=4.20,<5" "pytest>=8,<10"
export CONSOLE_SCREENSHOTS="${CONSOLE_SCREENSHOTS:-$target/console-screenshots}"
# Selenium must use the driver given, never download one.
export SE_OFFLINE=true
export CPMEM_BIN="$(cd "$target" && pwd)/debug/cpmem"
if [ "${1:-}" = "--measure" ]; then
    # Timings of the list and of Disable at 209 and 10,000 CPs, printed (tests/console/measure.py).
    exec "$venv/bin/python" tests/console/measure.py
fi
"$venv/bin/python" -m pytest -q -s tests/console "$@"
