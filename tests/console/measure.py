"""Times the console in headless Chromium, printed, never asserted (not a test: run it with
`scripts/console-test.sh --measure`). With 209 study CPs and with 10,000 (the study's CPs
repeated under new cp_nums): from the Sign in click to a full first page of the list, and
from the Disable click to the CP page showing it. Each number is the median of 5."""

from __future__ import annotations

import json
import statistics

import conftest
from conftest import STUDY_FILE, Console, _chrome

FIRST_PAGE = """
    const done = arguments[arguments.length - 1];
    const want = arguments[0];
    const t0 = performance.now();
    const check = () => document.querySelectorAll('#cp-results tbody tr').length >= want
      && /match/.test(document.getElementById('cp-count').textContent);
    new MutationObserver((_, obs) => { if (check()) { obs.disconnect(); done(performance.now() - t0); } })
      .observe(document.body, { childList: true, subtree: true, characterData: true });
    [...document.querySelectorAll('button')].find(b => b.textContent === 'Sign in').click();
"""

DISABLE = """
    const done = arguments[arguments.length - 1];
    const t0 = performance.now();
    const check = () => { const s = document.getElementById('cp-status'); return s && s.textContent === 'disabled'; };
    new MutationObserver((_, obs) => { if (check()) { obs.disconnect(); done(performance.now() - t0); } })
      .observe(document.body, { childList: true, subtree: true, characterData: true });
    [...document.querySelectorAll('button')].find(b => b.textContent === 'Disable').click();
"""


def measure(console: Console, server, label: str, rows: int):
    first, disable = [], []
    cps = server["operator"].ok("GET", "/v1/cps?status=active&limit=5")["items"]
    for cp in cps:
        console.open("/console/")
        console.field("API key").send_keys(server["operator_key"])
        first.append(console.d.execute_async_script(FIRST_PAGE, rows))
        console.open(f"/console/cps/{cp['id']}")
        console.field("API key").send_keys(server["operator_key"])
        console.button("Sign in").click()
        console.field("Reason").send_keys("measuring")
        disable.append(console.d.execute_async_script(DISABLE))
    print(f"{label}: sign-in click to {rows} rows: median {statistics.median(first):.0f} ms "
          f"(min {min(first):.0f}, max {max(first):.0f}); Disable to shown: median "
          f"{statistics.median(disable):.0f} ms (min {min(disable):.0f}, max {max(disable):.0f})")


def main():
    gen = conftest.server.__wrapped__()
    server = next(gen)
    driver = _chrome()
    driver.set_script_timeout(60)
    console = Console(driver, server["base"])
    try:
        measure(console, server, "210 CPs (one page of 500)", 210)
        study = json.loads(STUDY_FILE.read_text())
        extra = []
        n = 10_000 - 210
        for i in range(n):
            cp = dict(study[i % len(study)])
            cp["cp_num"] = 100_000 + i
            extra.append(cp)
        for at in range(0, len(extra), 400):  # under the 1 MiB body limit
            server["admin"].ok("POST", "/v1/import", json.dumps(extra[at:at + 400]).encode())
        total = server["operator"].ok("GET", "/v1/cps/count")["count"]
        measure(console, server, f"{total} CPs (first page of 500)", 500)
    finally:
        driver.quit()
        next(gen, None)


if __name__ == "__main__":
    main()
