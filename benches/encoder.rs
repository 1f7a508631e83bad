//! Encoder throughput against the Python reference (`timing` in minilm-reference.json).
//!
//! `cargo bench --bench encoder` (a release build; the model must have been fetched).

#[path = "../tests/support/study.rs"]
mod study;

use std::collections::HashSet;
use std::time::Instant;

use cpmem::ml::encoder::{CachedEncoder, SentenceEncoder, model_dir_from_env};

const REFERENCE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/fixtures/minilm-reference.json"
);
const RUNS: usize = 3;

/// Seconds of `RUNS` runs of `f`.
fn time(mut f: impl FnMut()) -> Vec<f64> {
    (0..RUNS)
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

fn reference_timing(key: &str) -> Option<Vec<f64>> {
    let text = std::fs::read_to_string(REFERENCE).ok()?;
    let doc: serde_json::Value = serde_json::from_str(&text).ok()?;
    let runs = doc["timing"][key].as_array()?;
    Some(runs.iter().filter_map(serde_json::Value::as_f64).collect())
}

fn report(label: &str, sentences: usize, runs: &[f64], reference_key: Option<&str>) {
    let m = median(runs);
    let mut line = format!(
        "{label:<46} {:>8.1} sentences/s  median {m:.3} s  {}",
        sentences as f64 / m,
        fmt(runs)
    );
    if let Some(r) = reference_key.and_then(reference_timing) {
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
    let dir = model_dir_from_env();
    let t = Instant::now();
    let encoder = SentenceEncoder::load(&dir).unwrap_or_else(|e| panic!("{e}"));
    let load = t.elapsed().as_secs_f64();
    let python_load = reference_timing("model_load_s")
        .map(|r| format!(" (python {})", fmt(&r)))
        .unwrap_or_default();
    println!("model load {load:.3} s{python_load}");

    let raw = study::load_raw();
    let all = study::node_sentences(&raw);
    let all: Vec<&str> = all.iter().map(String::as_str).collect();
    let mut seen = HashSet::new();
    let distinct: Vec<&str> = all.iter().copied().filter(|s| seen.insert(*s)).collect();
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
        Some("encode_one_sentence_at_a_time_all_nodes_s"),
    );

    let encoder = encoder.with_batch_size(32);
    let runs = time(|| drop(encoder.encode(&all).unwrap()));
    report(
        "all node sentences, batches of 32, no cache",
        all.len(),
        &runs,
        Some("encode_all_node_sentences_s"),
    );
    let runs = time(|| drop(encoder.encode(&distinct).unwrap()));
    report(
        "distinct node sentences, batches of 32",
        distinct.len(),
        &runs,
        Some("encode_distinct_sentences_s"),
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
        Some("encode_all_node_sentences_s"),
    );
    let runs = time(|| drop(cached.encode(&all).unwrap()));
    report("all node sentences, warm cache", all.len(), &runs, None);
}
