"""sentence-transformers on the same model and sentences as `cargo bench --bench encoder`, so
both are measured in one run on one machine. Reads {"model_dir", "sentences", "runs"} as JSON
on stdin and prints timings in seconds as JSON: model load, then the runs of each case."""

import json
import sys
import time


def timed(f, runs):
    out = []
    for _ in range(runs):
        t = time.perf_counter()
        f()
        out.append(time.perf_counter() - t)
    return out


def main():
    job = json.load(sys.stdin)
    t = time.perf_counter()
    import torch
    from sentence_transformers import SentenceTransformer

    torch.set_num_threads(job.get("threads", torch.get_num_threads()))
    model = SentenceTransformer(job["model_dir"], device="cpu")
    load = time.perf_counter() - t
    sentences = job["sentences"]
    distinct = list(dict.fromkeys(sentences))
    runs = job["runs"]

    def one_at_a_time():
        for s in sentences:
            model.encode([s])

    result = {
        "threads": torch.get_num_threads(),
        "model_load_s": [load],
        "one_at_a_time_s": timed(one_at_a_time, runs),
        "batched_32_s": timed(lambda: model.encode(sentences, batch_size=32), runs),
        "distinct_batched_32_s": timed(lambda: model.encode(distinct, batch_size=32), runs),
    }
    json.dump(result, sys.stdout)


if __name__ == "__main__":
    main()
