//! `cpmem embed`: sentence vectors on stdout.

use std::io::Write;
use std::path::Path;

use crate::domain::Encoder;
use crate::ml::encoder::SentenceEncoder;

/// Embeds `sentences` with `encoder` (its model found from `model_dir`, see
/// [`crate::ml::encoder::encoder_dir`]) and writes the vectors to stdout, in input
/// order: one line of space-separated numbers per sentence, or with `json`
/// `{"model": ..., "dim": ..., "vectors": [[...], ...]}`.
pub fn run_embed(
    model_dir: &Path,
    encoder: Encoder,
    sentences: &[String],
    json: bool,
) -> anyhow::Result<()> {
    let encoder = SentenceEncoder::load_encoder(model_dir, encoder)?;
    let refs: Vec<&str> = sentences.iter().map(String::as_str).collect();
    let vectors = encoder.encode(&refs)?;
    let mut out = std::io::stdout().lock();
    if json {
        let doc = serde_json::json!({
            "model": encoder.model_name(),
            "dim": encoder.dim(),
            "vectors": vectors,
        });
        serde_json::to_writer(&mut out, &doc)?;
        writeln!(out)?;
    } else {
        for v in &vectors {
            let line: Vec<String> = v.iter().map(f32::to_string).collect();
            writeln!(out, "{}", line.join(" "))?;
        }
    }
    Ok(())
}
