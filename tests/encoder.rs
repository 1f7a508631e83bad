//! The sentence encoders (MiniLM and MPNet) against the Python reference and the study data.
//!
//! Needs the models (`cpmem model fetch`, `cpmem model fetch --model mpnet`). Without them
//! these tests say so and pass, except under `CI=true`, where a missing model fails the run:
//! CI must never skip the check.

#[path = "support/study.rs"]
mod study;

use std::collections::HashSet;

use cpmem::domain::Encoder;
use cpmem::ml::encoder::{
    CachedEncoder, EncoderError, FETCH_COMMAND, FETCH_MPNET_COMMAND, SentenceEncoder,
    model_dir_from_env,
};
use cpmem::ml::rgcn::parameter_count;
use serde::Deserialize;

const REFERENCE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/fixtures/minilm-reference.json"
);

#[derive(Deserialize)]
struct Reference {
    dim: usize,
    sentences: Vec<String>,
    vectors: Vec<Vec<f32>>,
}

const MPNET_REFERENCE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/fixtures/mpnet-reference.json"
);

fn reference() -> Reference {
    read_reference(REFERENCE)
}

fn read_reference(path: &str) -> Reference {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).expect("reference fixture parses")
}

/// The MiniLM encoder, or `None` (with a message) when the model is absent outside CI.
fn encoder() -> Option<SentenceEncoder> {
    load(Encoder::Minilm)
}

/// `encoder`'s model, or `None` (with a message) when it is absent outside CI.
fn load(encoder: Encoder) -> Option<SentenceEncoder> {
    match SentenceEncoder::load_encoder(&model_dir_from_env(), encoder) {
        Ok(e) => Some(e),
        Err(e) if std::env::var("CI").is_ok_and(|v| v == "true") => {
            panic!("CI=true and the encoder model is unavailable: {e}")
        }
        Err(e) => {
            eprintln!("SKIPPED (no model; run `{FETCH_COMMAND}`): {e}");
            None
        }
    }
}

fn cosine(a: &[f32], b: &[f32]) -> f64 {
    let dot: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| f64::from(*x) * f64::from(*y))
        .sum();
    let na: f64 = a.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt();
    let nb: f64 = b.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt();
    dot / (na * nb)
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

fn assert_matches_reference(label: &str, reference: &Reference, got: &[Vec<f32>]) {
    let mut worst_cos = f64::INFINITY;
    let mut worst_diff = 0.0f32;
    for ((sentence, want), got) in reference.sentences.iter().zip(&reference.vectors).zip(got) {
        assert_eq!(got.len(), want.len(), "{sentence:?}");
        let (c, d) = (cosine(got, want), max_abs_diff(got, want));
        assert!(c >= 0.9999, "{label}: cosine {c} for {sentence:?}");
        assert!(d <= 1e-4, "{label}: max abs diff {d} for {sentence:?}");
        worst_cos = worst_cos.min(c);
        worst_diff = worst_diff.max(d);
    }
    eprintln!(
        "{label}: min cosine {worst_cos:.9} (1 - cos = {:.1e}), max abs diff {worst_diff:.3e}",
        1.0 - worst_cos
    );
}

#[test]
fn vectors_match_the_python_sentence_transformers_reference() {
    let Some(encoder) = encoder() else { return };
    let reference = reference();
    assert_eq!(encoder.dim(), reference.dim);
    assert_eq!(reference.sentences.len(), reference.vectors.len());
    let sentences: Vec<&str> = reference.sentences.iter().map(String::as_str).collect();

    let batched = encoder.encode(&sentences).unwrap();
    assert_matches_reference("batched", &reference, &batched);

    let one_by_one: Vec<Vec<f32>> = sentences
        .iter()
        .map(|s| encoder.encode_one(s).unwrap())
        .collect();
    assert_matches_reference("one at a time", &reference, &one_by_one);
}

#[test]
fn same_input_gives_bit_identical_vectors() {
    let Some(encoder) = encoder() else { return };
    let reference = reference();
    let sentences: Vec<&str> = reference.sentences.iter().map(String::as_str).collect();
    let first = encoder.encode(&sentences).unwrap();
    let again = encoder.encode(&sentences).unwrap();
    let reloaded = SentenceEncoder::load(&model_dir_from_env())
        .unwrap()
        .encode(&sentences)
        .unwrap();
    let bits = |v: &[Vec<f32>]| -> Vec<u32> { v.iter().flatten().map(|x| x.to_bits()).collect() };
    assert_eq!(bits(&first), bits(&again));
    assert_eq!(bits(&first), bits(&reloaded));
}

#[test]
fn every_node_sentence_of_the_209_study_cps_is_embedded() {
    let raw = study::load_raw();
    assert_eq!(study::usable_cps(&raw).len(), 209);
    let all = study::node_sentences(&raw);
    let distinct: HashSet<&str> = all.iter().map(String::as_str).collect();
    assert_eq!(all.len(), 755);
    assert_eq!(distinct.len(), 88);

    let Some(encoder) = encoder() else { return };
    let encoder = CachedEncoder::new(encoder);
    let refs: Vec<&str> = all.iter().map(String::as_str).collect();
    let vectors = encoder.encode(&refs).unwrap();
    assert_eq!(vectors.len(), 755);
    for (s, v) in all.iter().zip(&vectors) {
        let norm: f32 = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        assert!(
            v.len() == 384 && (norm - 1.0).abs() < 1e-5,
            "{s:?}: len {} norm {norm}",
            v.len()
        );
    }
    let stats = encoder.stats();
    assert_eq!(
        (stats.misses, stats.hits, stats.entries),
        (88, 755 - 88, 88)
    );

    // A second pass is all hits and returns the stored vectors.
    assert_eq!(encoder.encode(&refs).unwrap(), vectors);
    assert_eq!(encoder.stats().misses, 88);
}

#[test]
fn a_missing_model_dir_names_the_fetch_command() {
    let err = SentenceEncoder::load("/nonexistent/cpmem-model".as_ref()).unwrap_err();
    assert!(matches!(err, EncoderError::ModelUnavailable { .. }));
    let message = err.to_string();
    assert!(
        message.contains(FETCH_COMMAND) && message.contains("/nonexistent/cpmem-model"),
        "{message}"
    );
}

#[test]
fn a_corrupt_weights_file_names_the_fetch_command() {
    let Some(_) = encoder() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let src = model_dir_from_env();
    for f in [
        "config.json",
        "tokenizer.json",
        "modules.json",
        "sentence_bert_config.json",
    ] {
        std::fs::copy(src.join(f), tmp.path().join(f)).unwrap();
    }
    std::fs::write(tmp.path().join("model.safetensors"), b"truncated").unwrap();
    let message = SentenceEncoder::load(tmp.path()).unwrap_err().to_string();
    assert!(
        message.contains(FETCH_COMMAND) && message.contains("model.safetensors"),
        "{message}"
    );

    // A well-formed file without the tensors: every missing parameter is an error, not a
    // silently random weight.
    let empty_header = b"{}";
    let mut file = (empty_header.len() as u64).to_le_bytes().to_vec();
    file.extend_from_slice(empty_header);
    std::fs::write(tmp.path().join("model.safetensors"), file).unwrap();
    let message = SentenceEncoder::load(tmp.path()).unwrap_err().to_string();
    assert!(
        message.contains(FETCH_COMMAND) && message.contains("missing"),
        "{message}"
    );
}

#[test]
fn mpnet_matches_the_sentence_transformers_reference_and_is_bit_identical_across_loads() {
    // One test, so the 438 MB model is loaded only twice (the second load is the check).
    let Some(encoder) = load(Encoder::Mpnet) else {
        return;
    };
    let reference = read_reference(MPNET_REFERENCE);
    assert_eq!((encoder.dim(), reference.dim), (768, 768));
    assert_eq!(reference.sentences.len(), 28);
    assert_eq!(reference.vectors.len(), 28);
    let sentences: Vec<&str> = reference.sentences.iter().map(String::as_str).collect();

    let batched = encoder.encode(&sentences).unwrap();
    assert_matches_reference("mpnet batched", &reference, &batched);
    let one_by_one: Vec<Vec<f32>> = sentences
        .iter()
        .map(|s| encoder.encode_one(s).unwrap())
        .collect();
    assert_matches_reference("mpnet one at a time", &reference, &one_by_one);

    let bits = |v: &[Vec<f32>]| -> Vec<u32> { v.iter().flatten().map(|x| x.to_bits()).collect() };
    drop(encoder);
    let reloaded = load(Encoder::Mpnet).expect("loaded a moment ago");
    assert_eq!(bits(&batched), bits(&reloaded.encode(&sentences).unwrap()));
}

#[test]
fn the_rgcn_input_width_follows_the_encoder() {
    for (encoder, dim, parameters) in [
        (Encoder::Minilm, 384, 65_130),
        (Encoder::Mpnet, 768, 128_874),
    ] {
        let Some(loaded) = load(encoder) else {
            continue;
        };
        assert_eq!(loaded.dim(), dim, "{encoder:?}");
        assert_eq!(parameter_count(loaded.dim()), parameters, "{encoder:?}");
    }
}

#[test]
fn a_missing_mpnet_names_its_own_fetch_command() {
    let tmp = tempfile::tempdir().unwrap();
    let err = SentenceEncoder::load_encoder(&tmp.path().join("all-MiniLM-L6-v2"), Encoder::Mpnet)
        .unwrap_err();
    let message = err.to_string();
    assert!(
        message.contains(&format!("`{FETCH_MPNET_COMMAND}`"))
            && message.contains(&tmp.path().join("all-mpnet-base-v2").display().to_string()),
        "{message}"
    );
}
