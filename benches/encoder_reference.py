"""sentence-transformers timings for `cargo bench --bench encoder`, run by it in the same run.

Reads {"model": dir, "all": [...], "distinct": [...], "runs": n} on stdin and prints one JSON
object of run times in seconds: the same cases as the Rust side, on the same model files,
with 2 torch threads (the machine's cores). `scripts/st-venv.sh` makes the interpreter.
"""

import json
import sys
import time

import torch
from sentence_transformers import SentenceTransformer


def runs(n, f):
    out = []
    for _ in range(n):
        t = time.perf_counter()
        f()
        out.append(time.perf_counter() - t)
    return out


def main():
    job = json.load(sys.stdin)
    torch.set_num_threads(2)
    n = job["runs"]
    t = time.perf_counter()
    model = SentenceTransformer(job["model"], device="cpu")
    load = time.perf_counter() - t
    every, distinct = job["all"], job["distinct"]
    with torch.inference_mode():
        model.encode(distinct[:8], batch_size=32)  # warm-up, as the Rust side is warm
        result = {
            "model_load": [load],
            "one_at_a_time": runs(n, lambda: [model.encode([s]) for s in distinct]),
            "distinct_batch_32": runs(n, lambda: model.encode(distinct, batch_size=32)),
            "all_batch_32": runs(n, lambda: model.encode(every, batch_size=32)),
            "torch": torch.__version__,
            "threads": torch.get_num_threads(),
        }
    json.dump(result, sys.stdout)


main()
