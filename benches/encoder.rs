//! Encoder throughput against the Python reference (`timing` in minilm-reference.json).
//!
//! `cargo bench --bench encoder` (a release build; the model must have been fetched).
//! `CPMEM_BENCH_ENCODER=mpnet` measures MPNet instead; with `CPMEM_BENCH_PYTHON` naming a
//! Python that has sentence-transformers, the same model and sentences also go through it in
//! the same run (benches/sentence_transformers_timing.py), in place of the fixture's figures.

#[path = "../tests/support/study.rs"]
mod study;

use std::collections::HashSet;
use std::time::Instant;

use cpmem::domain::Encoder;
use cpmem::ml::encoder::{CachedEncoder, SentenceEncoder, encoder_dir, model_dir_from_env};

const REFERENCE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/fixtures/minilm-reference.json"
);
/// Runs of each case (`CPMEM_BENCH_RUNS`, default 3).
fn runs() -> usize {
    std::env::var("CPMEM_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3)
        .max(1)
}

/// Seconds of [`runs`] runs of `f`.
fn time(mut f: impl FnMut()) -> Vec<f64> {
    (0..runs())
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect()
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn fmt(v: &[f64]) -> String {
    let runs: Vec<String> = v.iter().map(|s| format!("{s:.3}")).collect();
    format!("[{}] s", runs.join(", "))
}

/// Python's timings: measured in this run when `CPMEM_BENCH_PYTHON` is set, else the
/// fixture's (MiniLM only).
struct Python(Option<serde_json::Value>);

impl Python {
    fn measure(model_dir: &std::path::Path, sentences: &[&str], encoder: Encoder) -> Self {
        let Ok(python) = std::env::var("CPMEM_BENCH_PYTHON") else {
            return Self((encoder == Encoder::Minilm).then(|| {
                let text = std::fs::read_to_string(REFERENCE).unwrap_or_default();
                serde_json::from_str::<serde_json::Value>(&text).unwrap_or_default()["timing"]
                    .clone()
            }));
        };
        let script = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/benches/sentence_transformers_timing.py"
        );
        let job = serde_json::json!({
            "model_dir": model_dir, "sentences": sentences, "runs": runs(),
            "threads": std::thread::available_parallelism().map_or(1, usize::from),
        });
        let mut child = std::process::Command::new(&python)
            .arg(script)
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{python}: {e}"));
        serde_json::to_writer(child.stdin.take().expect("stdin"), &job).expect("job sent");
        let out = child.wait_with_output().expect("python ran");
        assert!(out.status.success(), "{python} {script} failed");
        Self(Some(
            serde_json::from_slice(&out.stdout).expect("timings parse"),
        ))
    }

    /// `fixture_key` in the fixture, `live_key` in a live measurement.
    fn runs(&self, fixture_key: &str, live_key: &str) -> Option<Vec<f64>> {
        let doc = self.0.as_ref()?;
        let runs = doc
            .get(live_key)
            .or_else(|| doc.get(fixture_key))?
            .as_array()?;
        Some(runs.iter().filter_map(serde_json::Value::as_f64).collect())
    }
}

fn report(label: &str, sentences: usize, runs: &[f64], reference: Option<Vec<f64>>) {
    let m = median(runs);
    let mut line = format!(
        "{label:<46} {:>8.1} sentences/s  median {m:.3} s  {}",
        sentences as f64 / m,
        fmt(runs)
    );
    if let Some(r) = reference {
        let rm = median(&r);
        line.push_str(&format!(
            "  | python {} median {rm:.3} s, {:.2}x",
            fmt(&r),
            rm / m
        ));
    }
    println!("{line}");
}

fn main() {
    // `cargo bench` passes `--bench`; nothing to parse.
    let kind = std::env::var("CPMEM_BENCH_ENCODER")
        .ok()
        .and_then(|v| Encoder::parse(&v))
        .unwrap_or_default();
    let dir = encoder_dir(&model_dir_from_env(), kind);
    let raw = study::load_raw();
    let all = study::node_sentences(&raw);
    let mut all: Vec<&str> = all.iter().map(String::as_str).collect();
    let mut seen = HashSet::new();
    let distinct: Vec<&str> = all.iter().copied().filter(|s| seen.insert(*s)).collect();
    // `CPMEM_BENCH_DISTINCT=1`: every case on the 88 distinct texts only, for a quick run of
    // the big model (the 755 repeat them; the cold cache encodes exactly these).
    if std::env::var("CPMEM_BENCH_DISTINCT").is_ok_and(|v| v == "1") {
        all = distinct.clone();
    }
    let python = Python::measure(&dir, &all, kind);

    let t = Instant::now();
    let encoder = SentenceEncoder::load(&dir).unwrap_or_else(|e| panic!("{e}"));
    let load = t.elapsed().as_secs_f64();
    let python_load = python
        .runs("model_load_s", "model_load_s")
        .map(|r| format!(" (python {})", fmt(&r)))
        .unwrap_or_default();
    println!("{} model load {load:.3} s{python_load}", kind.as_str());
    println!(
        "{} node sentences of {} CPs, {} distinct; {} threads",
        all.len(),
        study::usable_cps(&raw).len(),
        distinct.len(),
        std::thread::available_parallelism().map_or(1, usize::from)
    );

    let runs = time(|| {
        for s in &all {
            encoder.encode_one(s).unwrap();
        }
    });
    report(
        "all node sentences, one at a time",
        all.len(),
        &runs,
        python.runs(
            "encode_one_sentence_at_a_time_all_nodes_s",
            "one_at_a_time_s",
        ),
    );

    let encoder = encoder.with_batch_size(32);
    let runs = time(|| drop(encoder.encode(&all).unwrap()));
    report(
        "all node sentences, batches of 32, no cache",
        all.len(),
        &runs,
        python.runs("encode_all_node_sentences_s", "batched_32_s"),
    );
    let runs = time(|| drop(encoder.encode(&distinct).unwrap()));
    report(
        "distinct node sentences, batches of 32",
        distinct.len(),
        &runs,
        python.runs("encode_distinct_sentences_s", "distinct_batched_32_s"),
    );

    let encoder = encoder.with_batch_size(256);
    let runs = time(|| drop(encoder.encode(&all).unwrap()));
    report(
        "all node sentences, batches of 256, no cache",
        all.len(),
        &runs,
        None,
    );

    let cached = CachedEncoder::new(encoder.with_batch_size(32));
    let runs = time(|| {
        cached.clear();
        drop(cached.encode(&all).unwrap());
    });
    report(
        "all node sentences, cold cache (batch 32)",
        all.len(),
        &runs,
        python.runs("encode_all_node_sentences_s", "batched_32_s"),
    );
    let runs = time(|| drop(cached.encode(&all).unwrap()));
    report("all node sentences, warm cache", all.len(), &runs, None);
}
