"""The operator console in a real Chromium, against a live cpmem with the 209 study CPs.

Tests run in file order and share one browser and one server; each writes a screenshot of
the page it looked at under target/console-screenshots/. Timings are printed, not asserted."""

from __future__ import annotations

import json
import time

from selenium.webdriver.common.by import By

from conftest import STUDY_FILE, XSS_NAME, Console, Http

STUDY_DIR = STUDY_FILE.parent


def script_errors(console: Console):
    """Uncaught errors and CSP violations (failed API calls the page handled are not errors)."""
    return [e["message"] for e in console.errors()
            if "Uncaught" in e["message"] or "Content Security Policy" in e["message"]]


def cp_by_num(server, num: int):
    return server["operator"].ok("GET", f"/v1/cps?cp_num={num}")["items"][0]


def facts_for(cp):
    return [{k: v for k, v in c.items() if v is not None} for c in cp["situation"]]


def match_ids(server, cp):
    answer = server["robot"].ok("POST", "/v1/match", {"facts": facts_for(cp), "limit": 500})
    return {m["id"] for m in answer["matches"]}


def test_a_robot_key_is_refused_with_the_reason(console, server):
    console.sign_in(server["robot_key"])
    message = console.text_of("#signin-status .error")
    assert "operator or admin key" in message
    assert "the key has robot" in message  # the API's own words
    assert not console.d.find_elements(By.XPATH, "//button[normalize-space()='Sign out']")
    console.shot("01-robot-key-refused")


def test_the_key_stays_out_of_urls_and_storage(console, server):
    console.sign_in(server["operator_key"])
    console.signed_in()
    key = server["operator_key"]
    assert key not in console.d.current_url
    stored = console.d.execute_script(
        "return JSON.stringify(Object.assign({}, localStorage)) + JSON.stringify(Object.assign({}, sessionStorage))"
        " + document.cookie")
    assert key not in stored
    console.button("Sign out").click()
    console.field("API key")
    assert not console.d.find_elements(By.XPATH, "//button[normalize-space()='Sign out']")


def test_sign_in_shows_209_cps_and_filters_by_participant(console, server):
    console.open("/console/")
    box = console.field("API key")
    box.send_keys(server["operator_key"])
    # From the Sign in click to the 209th row in the table (key check, count and list calls).
    elapsed = console.d.execute_async_script("""
        const done = arguments[arguments.length - 1];
        const t0 = performance.now();
        const check = () => document.querySelectorAll('#cp-results tbody tr').length >= 209;
        new MutationObserver((_, obs) => { if (check()) { obs.disconnect(); done(performance.now() - t0); } })
          .observe(document.body, { childList: true, subtree: true });
        [...document.querySelectorAll('button')].find(b => b.textContent === 'Sign in').click();
    """)
    print(f"\nMEASURE sign-in click to 209 rows: {elapsed:.1f} ms")
    console.wait(lambda: "210 CPs match" in console.text_of("#cp-count"), "the count")
    assert len(console.rows()) == 210  # the study's 209 and the XSS CP
    headers = [th.text for th in console.d.find_elements(By.CSS_SELECTOR, "#cp-results thead th")]
    assert headers == ["cp_num", "name", "participant", "round", "status", "success", "steps"]
    console.shot("02-cp-list")

    # A page-internal reload of the list (no key check): the list alone.
    elapsed = console.d.execute_async_script("""
        const done = arguments[arguments.length - 1];
        const t0 = performance.now();
        document.getElementById('cp-results').replaceChildren();
        const check = () => document.querySelectorAll('#cp-results tbody tr').length >= 209;
        new MutationObserver((_, obs) => { if (check()) { obs.disconnect(); done(performance.now() - t0); } })
          .observe(document.body, { childList: true, subtree: true });
        [...document.querySelectorAll('button')].find(b => b.textContent === 'Apply filters').click();
    """)
    print(f"MEASURE Apply filters to 209 rows: {elapsed:.1f} ms")

    console.field("Participant").send_keys("4081")
    console.button("Apply filters").click()
    expected = server["operator"].ok("GET", "/v1/cps/count?participant=4081")["count"]
    assert expected > 0
    console.wait(lambda: f"{expected} CP" in console.text_of("#cp-count"), "the filtered count")
    console.wait(lambda: len(console.rows()) == expected, "the filtered rows")
    cells = [r.find_elements(By.TAG_NAME, "td")[2].text for r in console.rows()]
    assert set(cells) == {"4081"}
    assert "participant=4081" in console.d.current_url
    console.shot("03-cp-list-participant-4081")


def test_paging_follows_the_cursor(console, server):
    console.open("/console/")  # a reload forgets the key
    console.field("API key")
    console.sign_in(server["operator_key"], "/console/cps?limit=100")
    console.wait(lambda: len(console.rows()) == 100, "page 1")
    first = console.rows()[0].text
    console.button("Next page").click()
    console.wait(lambda: console.rows() and console.rows()[0].text != first, "page 2")
    console.button("Next page").click()
    console.wait(lambda: len(console.rows()) == 10, "page 3 (210 = 100 + 100 + 10)")
    assert not console.button("Next page").is_enabled()
    console.button("Previous page").click()
    console.wait(lambda: len(console.rows()) == 100, "page 2 again")


def test_cp_90_shows_its_graph(console, server):
    cp = cp_by_num(server, 90)
    console.open(f"/console/cps/{cp['id']}")  # its own address: signs in, then shows it
    console.field("API key").send_keys(server["operator_key"])
    console.button("Sign in").click()
    console.wait(lambda: console._css("#cp-graph"), "the graph")
    assert console.text_of("#cp-name") == cp["name"]
    vertices = console.d.find_elements(By.CSS_SELECTOR, "#cp-graph rect")
    actions = sum((s["human"] is not None) + (s["robot"] is not None) for s in cp["steps"])
    assert len(vertices) == 2 + actions  # cp, situation, one per action
    labels = [t.text for t in console.d.find_elements(By.CSS_SELECTOR, "#cp-graph text.edge-label")]
    assert labels[0] == "has_situation" and len(labels) == 1 + actions
    assert all(label.startswith("has_") for label in labels)
    console.shot("04-cp-90")


def test_disabling_cp_90_stops_it_matching(console, server):
    cp = cp_by_num(server, 90)
    deadline = time.monotonic() + 5  # the tick index follows the store within a second
    while cp["id"] not in match_ids(server, cp):
        assert time.monotonic() < deadline, "CP 90 does not match its own situation"
        time.sleep(0.1)
    console.open("/console/")
    console.sign_in(server["operator_key"], f"/console/cps/{cp['id']}")
    console.field("Reason").send_keys("wrong rock pile in the situation")
    elapsed = console.d.execute_async_script("""
        const done = arguments[arguments.length - 1];
        const t0 = performance.now();
        const check = () => { const s = document.getElementById('cp-status'); return s && s.textContent === 'disabled'; };
        new MutationObserver((_, obs) => { if (check()) { obs.disconnect(); done(performance.now() - t0); } })
          .observe(document.body, { childList: true, subtree: true, characterData: true });
        [...document.querySelectorAll('button')].find(b => b.textContent === 'Disable').click();
    """)
    print(f"\nMEASURE Disable click to the page showing disabled: {elapsed:.1f} ms")
    assert "wrong rock pile" in console.text_of("#cp-status-reason")
    stored = server["operator"].ok("GET", f"/v1/cps/{cp['id']}")
    assert stored["status"] == "disabled"
    assert stored["status_reason"] == "wrong rock pile in the situation"
    deadline = time.monotonic() + 5
    while cp["id"] in match_ids(server, cp):
        assert time.monotonic() < deadline, "CP 90 still matches 5 s after it was disabled"
        time.sleep(0.1)
    console.shot("05-cp-90-disabled")
    # Its history shows the change.
    console.wait(lambda: any("cp.disable" in r.text for r in console.rows("section tbody tr")), "the audit row")

    # Back in the list, filtered by status, it is there.
    console.link("← All CPs").click()
    console.field("Status")
    elapsed = console.d.execute_async_script("""
        const done = arguments[arguments.length - 1];
        const t0 = performance.now();
        const select = document.getElementById('filter-status');
        select.value = 'disabled';
        const check = () => [...document.querySelectorAll('#cp-results tbody tr')].some(r => r.cells[0].textContent === '90')
          && document.querySelectorAll('#cp-results tbody tr').length === 1;
        new MutationObserver((_, obs) => { if (check()) { obs.disconnect(); done(performance.now() - t0); } })
          .observe(document.body, { childList: true, subtree: true });
        [...document.querySelectorAll('button')].find(b => b.textContent === 'Apply filters').click();
    """)
    print(f"MEASURE status=disabled filter to the table showing CP 90: {elapsed:.1f} ms")

    # Enable again so later scenarios (training) see all 209.
    console.link(cp["name"]).click()
    console.field("Reason").send_keys("fixed")
    console.button("Enable").click()
    console.wait(lambda: console.text_of("#cp-status") == "active", "enabled again")


def test_a_concurrent_edit_shows_the_conflict(console, server):
    cp = cp_by_num(server, 91)
    first = console.d.current_window_handle
    console.open(f"/console/cps/{cp['id']}")
    console.field("API key").send_keys(server["operator_key"])
    console.button("Sign in").click()
    console.field("Name")
    console.d.switch_to.new_window("tab")
    second = console.d.current_window_handle
    console.open(f"/console/cps/{cp['id']}")
    console.field("API key").send_keys(server["operator_key"])
    console.button("Sign in").click()
    console.field("Name")

    console.d.switch_to.window(first)
    name = console.field("Name")
    name.clear()
    name.send_keys("Renamed in the first session")
    console.button("Save changes").click()
    console.wait(lambda: console.text_of("#cp-name") == "Renamed in the first session", "the first save")

    console.d.switch_to.window(second)
    name = console.field("Name")
    name.clear()
    name.send_keys("Renamed in the second session")
    console.button("Save changes").click()
    conflict = console.text_of("#edit-conflict")
    assert "changed by someone else" in conflict
    assert "stale" in conflict  # the API's message
    console.shot("06-edit-conflict")
    assert server["operator"].ok("GET", f"/v1/cps/{cp['id']}")["name"] == "Renamed in the first session"
    console.button("Reload the current version").click()
    console.wait(lambda: console.text_of("#cp-name") == "Renamed in the first session", "the reload")
    console.d.close()
    console.d.switch_to.window(first)


def test_a_cp_named_like_markup_shows_as_text(console, server):
    cp = server["xss"]
    console.open("/console/")
    console.sign_in(server["operator_key"], "/console/cps?participant=9999")
    console.wait(lambda: len(console.rows()) == 1, "the XSS CP in the list")
    assert console.rows()[0].find_elements(By.TAG_NAME, "td")[1].text == XSS_NAME
    assert not console.d.find_elements(By.CSS_SELECTOR, "#cp-results img")
    console.link(XSS_NAME).click()
    console.wait(lambda: console.text_of("#cp-name") == XSS_NAME, "the XSS CP's page")
    assert not console.d.find_elements(By.CSS_SELECTOR, "main img, main script")
    page_text = console.d.find_element(By.TAG_NAME, "main").text
    assert "<script>alert(2)</script>" in page_text
    assert script_errors(console) == []
    console.shot("07-xss-as-text")
    # The server's CSP forbids inline script outright.
    status, _, headers = server["admin"].call("GET", "/console/")
    assert status == 200
    assert "script-src 'self'" in headers["Content-Security-Policy"]
    assert "unsafe-inline" not in headers["Content-Security-Policy"]


def test_an_operator_sees_no_admin_and_the_server_refuses(console, server):
    console.open("/console/")
    console.sign_in(server["operator_key"])
    console.signed_in()
    nav = console.d.find_element(By.ID, "nav").text
    assert "CPs" in nav and "Admin" not in nav
    cp = cp_by_num(server, 92)
    console.open(f"/console/cps/{cp['id']}")
    console.field("API key").send_keys(server["operator_key"])
    console.button("Sign in").click()
    console.field("Name")
    assert not console.d.find_elements(By.XPATH, "//button[normalize-space()='Delete']")
    console.d.execute_script("history.pushState(null, '', '/console/admin'); dispatchEvent(new PopStateEvent('popstate'))")
    console.wait(lambda: "needs an admin key" in console.d.find_element(By.TAG_NAME, "main").text, "the refusal")
    console.shot("08-operator-no-admin")
    # Whatever the page shows, the server itself says no.
    for method, path in (("GET", "/v1/keys"), ("DELETE", f"/v1/cps/{cp['id']}"),
                         ("POST", "/v1/import")):
        status, answer, _ = server["operator"].call(method, path, b"[]" if method == "POST" else None)
        assert status == 403, (method, path, status)
        assert answer["error"]["code"] == "forbidden"


def test_an_admin_deletes_a_cp_after_confirming(console, server):
    cp = cp_by_num(server, 93)
    console.open(f"/console/cps/{cp['id']}")
    console.field("API key").send_keys(server["admin_key"])
    console.button("Sign in").click()
    console.signed_in()
    assert "Admin" in console.d.find_element(By.ID, "nav").text
    console.button("Delete").click()
    console.button("Keep it").click()
    assert server["admin"].call("GET", f"/v1/cps/{cp['id']}")[0] == 200
    console.button("Delete").click()
    console.button("Yes, delete").click()
    console.wait(lambda: console._css("#cp-count"), "the list after the delete")
    assert server["admin"].call("GET", f"/v1/cps/{cp['id']}")[0] == 404


def test_pin_and_unpin(console, server):
    cp = cp_by_num(server, 94)
    console.open(f"/console/cps/{cp['id']}")
    console.field("API key").send_keys(server["operator_key"])
    console.button("Sign in").click()
    console.button("Pin").click()
    console.wait(lambda: console.text_of("#pin-state").startswith("Pinned"), "pinned")
    assert server["operator"].ok("GET", "/v1/preload")["cps"] == [cp["id"]]
    console.button("Unpin").click()
    console.wait(lambda: console.text_of("#pin-state") == "Not pinned.", "unpinned")
    assert server["operator"].ok("GET", "/v1/preload")["cps"] == []


def test_the_match_playground_explains_matches(console, server):
    cp = cp_by_num(server, 90)
    console.open("/console/")
    console.sign_in(server["operator_key"], "/console/match")
    console.wait(lambda: console._one("//summary[normalize-space()='Paste facts as JSON']"), "the JSON box").click()
    box = console.field("Facts JSON")
    box.send_keys(json.dumps({"facts": facts_for(cp), "limit": 5}))
    console.button("Use this JSON").click()
    console.button("Match").click()
    expected = server["robot"].ok("POST", "/v1/match", {"facts": facts_for(cp), "limit": 5, "explain": True})
    console.wait(lambda: f"{expected['total']} CPs hold" in console.text_of("#match-total"), "the answer")
    cards = console.d.find_elements(By.CSS_SELECTOR, "#match-results .match")
    first = cards[0]
    assert expected["matches"][0]["name"] in first.text
    assert "yes" in first.find_element(By.TAG_NAME, "tbody").text  # its truth table
    assert len(cards) == len(expected["matches"]) + len(expected.get("near_misses") or [])
    console.shot("09-match-playground")

    # A fact that is not JSON is refused next to the box.
    box.clear()
    box.send_keys("{not json")
    console.button("Use this JSON").click()
    assert "Not JSON" in console.text_of("details .error")


def test_a_50_epoch_run_succeeds_and_activating_it_changes_the_preload(console, server):
    console.open("/console/")
    console.sign_in(server["operator_key"], "/console/training")
    epochs = console.field("Epochs")
    epochs.clear()
    epochs.send_keys("50")
    console.field("Seeded trainings (runs)").send_keys("2")
    console.button("Start run").click()
    console.wait(lambda: console._css("#run-status"), "the run page")
    seen = set()

    def finished():
        status = console.text_of("#run-status")
        seen.add(status)
        return status in ("succeeded", "failed", "cancelled") and status
    status = console.wait(finished, "the run to finish", seconds=600)
    assert status == "succeeded", seen
    console.wait(lambda: len(console._css("#plots img[data-plot]")) == 2, "both plots")
    for img in console._css("#plots img[data-plot]"):
        console.wait(lambda: console.d.execute_script(
            "return arguments[0].complete && arguments[0].naturalWidth > 0", img), "the plot to load")
    clusters = console.rows("section[aria-labelledby=clusters-title] tbody tr")
    assert len(clusters) == 5
    picks = console.rows("section[aria-labelledby=picks-title] tbody tr")
    assert len(picks) == 2  # the form's "runs", not the settings' five
    selected = console.text_of("#run-selected")
    run_id = console.d.current_url.rsplit("/", 1)[1]
    run = server["operator"].ok("GET", f"/v1/training-runs/{run_id}")
    assert run["overrides"] == {"epochs": 50, "seed": None, "k": None, "runs": 2, "encoder": None}
    pick = run["result"]["selected"]["cp"]
    assert pick["name"] in selected
    console.shot("10-training-run")

    console.button("Activate").click()
    console.wait(lambda: "Activated" in console.text_of("[role=status]"), "the activation")
    episode = server["robot"].ok("POST", "/v1/episodes", {"participant": 4081, "round": 2, "condition": "memory"})
    assert [cp["id"] for cp in episode["preload"]] == [pick["id"]]
    assert episode["selection"]["run_id"] == run_id

    console.link("← Training").click()
    console.wait(lambda: pick["name"] in console.text_of("#active-selection"), "the active selection")
    console.shot("11-training")


def test_study_rounds_table_and_chart(console, server):
    csv = (STUDY_DIR / "data_aggregate_complete.csv").read_bytes()
    status, answer, _ = server["admin"].call("POST", "/v1/import-outcomes", csv, {"Content-Type": "text/csv"})
    assert status == 200, answer
    console.open("/console/")
    console.sign_in(server["operator_key"], "/console/study")
    rounds = server["operator"].ok("GET", "/v1/study/rounds")["rounds"]
    console.wait(lambda: len(console.rows("section[aria-labelledby=table-title] tbody tr")) == len(rounds), "the table")
    conditions = {r["condition"] for r in rounds}
    lines = console.d.find_elements(By.CSS_SELECTOR, "svg.chart polyline")
    assert len(lines) == len(conditions)
    console.shot("12-study")


def test_the_audit_log_filters_by_cp_actor_action_and_time(console, server):
    cp = cp_by_num(server, 95)
    status, _, _ = server["operator"].call("PATCH", f"/v1/cps/{cp['id']}", {"name": "audited rename"},
                                           {"If-Match": str(cp["version"])})
    assert status == 200
    console.open("/console/")
    console.sign_in(server["operator_key"], "/console/audit")
    console.field("CP or target id").send_keys(cp["id"])
    console.field("Action").send_keys("cp.update")
    console.button("Apply filters").click()
    rows = "#audit-results > .scroll > table > tbody > tr"
    console.wait(lambda: len(console.rows(rows)) == 1, "the one audit row")
    assert "1 → 2" in console.rows(rows)[0].text
    # The edit's before and after, side by side: field | before | after.
    changed = console.rows(rows)[0].find_elements(By.CSS_SELECTOR, "table.side tbody tr")
    assert [[c.text for c in r.find_elements(By.XPATH, "./*")] for r in changed] == \
        [["name", cp["name"], "audited rename"]]
    console.field("Action").clear()
    console.button("Apply filters").click()
    console.wait(lambda: len(console.rows(rows)) == 2, "its create and update")
    # By actor: the import was the admin's, the rename the operator's.
    console.field("Actor").send_keys("console-operator")
    console.button("Apply filters").click()
    console.wait(lambda: "actor=console-operator" in console.d.current_url
                 and len(console.rows(rows)) == 1, "the operator's one entry")
    assert console.rows(rows)[0].find_elements(By.TAG_NAME, "td")[2].text == "cp.update"
    # By time (UTC, to the minute): nothing of this CP happened before 2000.
    console.field("Actor").clear()
    set_value = "arguments[0].value = arguments[1]"
    console.d.execute_script(set_value, console.field("To (UTC)"), "2000-01-01T00:00")
    console.button("Apply filters").click()
    console.wait(lambda: "No audit entry matches" in console.text_of("#audit-results"), "an empty window")
    assert "to=2000-01-01T00%3A00%3A00.000Z" in console.d.current_url
    console.d.execute_script(set_value, console.field("To (UTC)"), "")
    console.d.execute_script(set_value, console.field("From (UTC)"), "2000-01-01T00:00")
    console.button("Apply filters").click()
    console.wait(lambda: "to=" not in console.d.current_url and len(console.rows(rows)) == 2, "since 2000")
    # A window that ends before it starts: the API's error, naming the field.
    console.d.execute_script(set_value, console.field("To (UTC)"), "1999-01-01T00:00")
    console.button("Apply filters").click()
    assert "must be after from (field: to)" in console.text_of("#audit-results .error")
    console.open("/console/")
    console.sign_in(server["operator_key"], "/console/audit?action=cp.update")
    console.wait(lambda: console.rows(rows), "the audit rows")
    actions = {r.find_elements(By.TAG_NAME, "td")[2].text for r in console.rows(rows)}
    assert actions == {"cp.update"}
    console.shot("13-audit")


def test_admin_creates_and_revokes_a_key_and_sees_readiness(console, server):
    console.open("/console/")
    console.sign_in(server["admin_key"], "/console/admin")
    console.wait(lambda: console.text_of("#readiness").startswith("ready"), "readiness")
    console.field("Key name").send_keys("console-made")
    console.button("Create key").click()
    secret = console.text_of("#new-secret")
    assert secret.startswith("cpmem_")
    status, _, _ = Http(server["base"], secret).call("POST", "/v1/match", {"facts": []})
    assert status == 200
    console.shot("14-admin")
    revoke = console.wait(lambda: console._one("//button[@aria-label='Revoke key console-made']"), "its revoke button")
    revoke.click()
    console.wait(lambda: not console._one("//button[@aria-label='Revoke key console-made']"), "the revoke")
    deadline = time.monotonic() + 10  # the key cache trusts a key for 5 s at most
    while Http(server["base"], secret).call("POST", "/v1/match", {"facts": []})[0] != 401:
        assert time.monotonic() < deadline, "the revoked key still works"
        time.sleep(0.2)


def test_admin_imports_a_study_file_with_progress_and_names_the_skipped(console, server, tmp_path):
    study = json.loads(STUDY_FILE.read_text())
    unusable = {sk["index"] for sk in server["imported"]["skipped"]}
    usable = [cp for i, cp in enumerate(study) if i not in unusable]
    cps = [dict(cp, cp_num=300_000 + i) for i, cp in enumerate(usable[:60])]
    cps.insert(55, dict(usable[0], cp_num=399_999, situation=[]))  # a CP without a situation
    upload = tmp_path / "part-of-the-study.json"
    upload.write_text(json.dumps(cps))
    console.open("/console/")
    console.sign_in(server["admin_key"], "/console/admin")
    console.field("Study JSON file").send_keys(str(upload))
    # Every value the progress bar takes, as the page shows it.
    console.d.execute_script("""
        window.importSeen = [];
        new MutationObserver(() => {
          const bar = document.getElementById('import-bar');
          if (bar && window.importSeen.at(-1) !== bar.value) window.importSeen.push(bar.value);
        }).observe(document.getElementById('import-result'), { childList: true, subtree: true });
    """)
    console.button("Import").click()
    summary = console.text_of("#import-result [role=status]")
    assert "read 60, created 60, already present 0, skipped 1" in summary
    seen = console.d.execute_script("return window.importSeen")
    assert seen == [0, 25, 50, 61], seen  # parts of 25 CPs, not one busy bar
    skipped = console.rows("#import-result tbody tr")
    assert len(skipped) == 1
    cells = [td.text for td in skipped[0].find_elements(By.TAG_NAME, "td")]
    assert cells[:3] == ["55", "399999", "situation"], cells  # its place in the whole file
    assert server["operator"].ok("GET", f"/v1/cps?cp_num={300_059}")["items"]
    console.shot("15-admin-import")
