//! Encoder throughput, side by side with sentence-transformers in the same run.
//!
//! `cargo bench --bench encoder` (a release build; the model must have been fetched). The
//! Python side is `benches/encoder_reference.py` under `$CPMEM_ST_PYTHON`, by default
//! `target/st-venv/bin/python` (`scripts/st-venv.sh` makes it); without it only the Rust
//! figures are printed, next to the fixture's old Python figures (MiniLM's only).
//! `CPMEM_BENCH_ENCODER=mpnet` measures MPNet instead; `CPMEM_BENCH_DISTINCT=1` runs every
//! case on the distinct texts only, for a quick run of the big model.

#[path = "../tests/support/study.rs"]
mod study;

use std::collections::HashSet;
use std::io::Write;
use std::process::{Command, Stdio};
use std::time::Instant;

use cpmem::domain::Encoder;
use cpmem::ml::encoder::{CachedEncoder, SentenceEncoder, encoder_dir, model_dir_from_env};

// The service's allocator (`src/main.rs`), so the figures are the service's: under glibc's a
// batch's large buffers can be mapped afresh, and faulted in, on every forward pass.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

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

/// sentence-transformers' run times for the same sentences, measured now, keyed as in
/// `encoder_reference.py`; `None` (with the reason) when its interpreter is missing or fails.
fn python_timings(model: &str, all: &[&str], distinct: &[&str]) -> Option<serde_json::Value> {
    let python = std::env::var("CPMEM_ST_PYTHON").unwrap_or_else(|_| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/target/st-venv/bin/python").to_owned()
    });
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/encoder_reference.py");
    let job = serde_json::json!({"model": model, "all": all, "distinct": distinct, "runs": RUNS});
    let child = Command::new(&python)
        .arg(script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn();
    let mut child = match child {
        Ok(c) => c,
        Err(e) => {
            println!("no sentence-transformers side ({python}: {e}); run scripts/st-venv.sh");
            return None;
        }
    };
    child
        .stdin
        .take()
        .expect("piped")
        .write_all(job.to_string().as_bytes())
        .ok()?;
    let out = child.wait_with_output().ok()?;
    if !out.status.success() {
        println!("sentence-transformers side failed ({})", out.status);
        return None;
    }
    serde_json::from_slice(&out.stdout).ok()
}

fn fixture_timing(key: &str) -> Option<Vec<f64>> {
    let text = std::fs::read_to_string(REFERENCE).ok()?;
    let doc: serde_json::Value = serde_json::from_str(&text).ok()?;
    let runs = doc["timing"][key].as_array()?;
    Some(runs.iter().filter_map(serde_json::Value::as_f64).collect())
}

fn runs_of(v: &serde_json::Value) -> Option<Vec<f64>> {
    Some(
        v.as_array()?
            .iter()
            .filter_map(serde_json::Value::as_f64)
            .collect(),
    )
}

fn report(label: &str, sentences: usize, runs: &[f64], python: Option<Vec<f64>>) {
    let m = median(runs);
    let mut line = format!(
        "{label:<46} {:>8.1} sentences/s  median {m:.3} s  {}",
        sentences as f64 / m,
        fmt(runs)
    );
    if let Some(r) = python {
        let rm = median(&r);
        line.push_str(&format!(
            "  | sentence-transformers {} median {rm:.3} s, {:.2}x",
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
    let t = Instant::now();
    let encoder = SentenceEncoder::load(&dir).unwrap_or_else(|e| panic!("{e}"));
    let load = t.elapsed().as_secs_f64();
    println!("{} ({})", kind.as_str(), encoder.model_name());

    let raw = study::load_raw();
    let all = study::node_sentences(&raw);
    let mut all: Vec<&str> = all.iter().map(String::as_str).collect();
    let mut seen = HashSet::new();
    let distinct: Vec<&str> = all.iter().copied().filter(|s| seen.insert(*s)).collect();
    // The 755 repeat the distinct texts; the cold cache encodes exactly these.
    if std::env::var("CPMEM_BENCH_DISTINCT").is_ok_and(|v| v == "1") {
        all = distinct.clone();
    }
    println!(
        "{} node sentences of {} CPs, {} distinct; {} threads",
        all.len(),
        study::usable_cps(&raw).len(),
        distinct.len(),
        std::thread::available_parallelism().map_or(1, usize::from)
    );
    // Python first, so neither side runs while the other does.
    let model = std::fs::canonicalize(&dir).unwrap_or(dir);
    let py = python_timings(&model.to_string_lossy(), &all, &distinct);
    let py_runs = |key: &str, fixture_key: &str| match &py {
        Some(p) => runs_of(&p[key]),
        None if kind == Encoder::Minilm => {
            fixture_timing(fixture_key).inspect(|_| print!("(fixture) "))
        }
        None => None,
    };
    match &py {
        Some(p) => println!(
            "model load {load:.3} s (sentence-transformers {} s); torch {} with {} threads",
            p["model_load"], p["torch"], p["threads"]
        ),
        None => println!("model load {load:.3} s"),
    }

    let runs = time(|| {
        for s in &distinct {
            encoder.encode_one(s).unwrap();
        }
    });
    report(
        "distinct node sentences, one at a time",
        distinct.len(),
        &runs,
        py_runs("one_at_a_time", ""),
    );

    let encoder = encoder.with_batch_size(32);
    let runs = time(|| drop(encoder.encode(&distinct).unwrap()));
    report(
        "distinct node sentences, batches of 32",
        distinct.len(),
        &runs,
        py_runs("distinct_batch_32", "encode_distinct_sentences_s"),
    );
    let runs = time(|| drop(encoder.encode(&all).unwrap()));
    report(
        "all node sentences, batches of 32, no cache",
        all.len(),
        &runs,
        py_runs("all_batch_32", "encode_all_node_sentences_s"),
    );

    let cached = CachedEncoder::new(encoder);
    let runs = time(|| {
        cached.clear();
        drop(cached.encode(&all).unwrap());
    });
    report(
        "all node sentences, cold cache (batch 32)",
        all.len(),
        &runs,
        py_runs("all_batch_32", "encode_all_node_sentences_s"),
    );
    let runs = time(|| drop(cached.encode(&all).unwrap()));
    report("all node sentences, warm cache", all.len(), &runs, None);
}
