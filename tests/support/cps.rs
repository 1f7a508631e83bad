//! The study CPs through the real importer, the encoder (or its absence, per the CI rule),
//! and a deterministic stand-in embedder for tests that are about structure, not text.

use cpmem::domain::PatternContent;
use cpmem::importer::parse_study;
use cpmem::ml::encoder::{CachedEncoder, EncoderError, FETCH_COMMAND, model_dir_from_env};
use cpmem::ml::graph::TextEmbedder;

/// The study's CP export, in the folder `CPMEM_STUDY_DATA` names; a missing folder fails
/// the test with the reason, naming the setting.
pub fn raw_data() -> std::path::PathBuf {
    let dir = cpmem::config::study_data_dir();
    cpmem::config::study_file(&dir, cpmem::config::STUDY_CPS).unwrap_or_else(|e| panic!("{e}"))
}

/// The 209 usable study CPs, as the importer reads them.
pub fn study_patterns() -> Vec<PatternContent> {
    let bytes = std::fs::read(raw_data()).expect("raw-data.json reads");
    let parsed = parse_study(&bytes).expect("raw-data.json parses");
    assert_eq!(parsed.patterns.len(), 209, "the paper's 209 usable CPs");
    parsed.patterns
}

/// The encoder, or `None` (with a message) when the model is absent outside CI; under
/// `CI=true` a missing model fails the test.
pub fn encoder() -> Option<CachedEncoder> {
    match CachedEncoder::load(&model_dir_from_env()) {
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

/// Maps each sentence to a fixed pseudo-random unit vector (FNV hash seeding an LCG): the
/// same text always gives the same vector, different texts almost surely different ones.
pub struct HashEmbedder(pub usize);

impl TextEmbedder for HashEmbedder {
    fn dim(&self) -> usize {
        self.0
    }

    fn embed(&self, sentences: &[&str]) -> Result<Vec<Vec<f32>>, EncoderError> {
        Ok(sentences
            .iter()
            .map(|s| {
                let mut h: u64 = 0xcbf2_9ce4_8422_2325;
                for b in s.bytes() {
                    h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
                }
                let v: Vec<f32> = (0..self.0)
                    .map(|_| {
                        h = h
                            .wrapping_mul(6_364_136_223_846_793_005)
                            .wrapping_add(1_442_695_040_888_963_407);
                        ((h >> 40) as f32 / (1u64 << 24) as f32) - 0.5
                    })
                    .collect();
                let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
                v.into_iter().map(|x| x / norm).collect()
            })
            .collect())
    }
}
