"""Benchmark (numbers, not assertions): the robot on cpmem_client.matrx in the test's
MATRX world, with the adapter's default tick timeout (20 ms), against a running cpmem.

Prints the agent-side match latency (the client's `match`: encode, HTTP, decode) and the
whole `RobotMemory.tick` (reading the world too), p50/p99/max; the preload (opening an
episode) on a new and on a warm connection; answer bytes per tick at the default limit;
ticks the timeout cost; garbage collections during the run; and the server's own time for
the episode match from /metrics when it exports quantiles.

    python tests/matrx/bench.py --base http://127.0.0.1:8080 --admin-key cpmem_... [--ticks 2000]
"""

from __future__ import annotations

import argparse
import gc
import secrets
import statistics
import sys
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))

import usar  # noqa: E402
from cpmem_client import Client  # noqa: E402
from cpmem_client.matrx import RobotMemory  # noqa: E402
from test_world import PINNED, STUDY_FILE  # noqa: E402


def pct(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def line(name, values, unit="ms"):
    print(f"{name:<34} n={len(values):<5} p50={pct(values, .5):8.3f} p99={pct(values, .99):8.3f} "
          f"max={max(values):8.3f} {unit}")


def server_quantiles(admin: httpx.Client):
    text = admin.get("/metrics").text
    rows = [ln for ln in text.splitlines()
            if ln.startswith("cpmem_http_request_duration_seconds") and "/v1/episodes/{id}/match" in ln]
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", required=True)
    ap.add_argument("--admin-key", required=True)
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--tick-duration", type=float, default=0.0)
    ap.add_argument("--tick-timeout", type=float, default=0.02)
    ap.add_argument("--gc-freeze", action="store_true", help="gc.freeze() after the world is built")
    args = ap.parse_args()

    admin = httpx.Client(base_url=args.base, headers={"Authorization": f"Bearer {args.admin_key}"}, timeout=30)
    if admin.get("/v1/cps", params={"limit": 1}).json().get("total", 0) < 200:
        admin.post("/v1/import", content=STUDY_FILE.read_bytes(), headers={"content-type": "application/json"})
    pinned = admin.post("/v1/cps", json=PINNED).json()["id"]
    admin.put("/v1/preload", json={"cps": [pinned]}).raise_for_status()
    robot_key = admin.post("/v1/keys", json={"name": "bench-matrx", "role": "robot"}).json()["secret"]

    # Preload: opening an episode on a new connection, then on a warm one.
    cold, warm = [], []
    for i in range(20):
        with Client(args.base, robot_key) as c:
            t0 = time.perf_counter()
            c.open_episode(f"bench-open-{secrets.token_hex(3)}", 1, "memory")
            cold.append((time.perf_counter() - t0) * 1000)
            t0 = time.perf_counter()
            c.open_episode(f"bench-open-{secrets.token_hex(3)}", 2, "memory")
            warm.append((time.perf_counter() - t0) * 1000)

    memory = RobotMemory(args.base, robot_key, participant=f"bench-{secrets.token_hex(4)}", round=1,
                         condition="memory", tick_timeout=args.tick_timeout)
    match_ms, http_ms, sizes = [], [], []
    inner_match = memory.client.match
    inner_post = memory.client._tick.post

    def timed_match(*a, **k):
        t0 = time.perf_counter()
        try:
            return inner_match(*a, **k)
        finally:
            match_ms.append((time.perf_counter() - t0) * 1000)

    def sized_post(path, content, timeout):
        t0 = time.perf_counter()
        status, body = inner_post(path, content, timeout)
        http_ms.append((time.perf_counter() - t0) * 1000)
        sizes.append(len(body))
        return status, body

    memory.client.match = timed_match
    memory.client._tick.post = sized_post
    record = usar.Record()
    builder = usar.build_world(memory, record, args.ticks, usar.the_participants_cp("Bench: large rock away"),
                               args.ticks // 4, tick_duration=args.tick_duration)
    if args.gc_freeze:
        gc.collect()
        gc.freeze()
    gc_before = [s["collections"] for s in gc.get_stats()]
    t0 = time.perf_counter()
    usar.run(builder)
    wall = time.perf_counter() - t0
    gc_after = [s["collections"] for s in gc.get_stats()]

    print(f"world: {len(record.ticks)} ticks in {wall:.1f} s (tick_duration {args.tick_duration}), "
          f"{memory.answered} answered, {memory.failures} failures (timeout {args.tick_timeout * 1000:.0f} ms), "
          f"{len(record.starts)} starts, {len(record.stops)} stops, {len(record.rewards)} rewards")
    line("preload, new connection", cold)
    line("preload, warm connection", warm)
    line("match (client: encode+HTTP+decode)", match_ms)
    line("match (HTTP only)", http_ms)
    line("RobotMemory.tick (world + match)", record.tick_ms)
    line("answer bytes per tick", sizes, "B")
    print(f"{'facts per tick':<34} mean={statistics.mean(len(t['facts']) for t in record.ticks):.1f}")
    print(f"{'gc collections (gen0, gen1, gen2)':<34} {[a - b for a, b in zip(gc_after, gc_before)]}")
    over = sum(1 for v in match_ms if v > 50)
    print(f"{'matches over 50 ms':<34} {over}")
    for row in server_quantiles(admin):
        print("server:", row)
    admin.put("/v1/preload", json={"cps": []})


if __name__ == "__main__":
    main()
