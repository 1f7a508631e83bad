//! Tokenization from the model's `tokenizer.json`, and (for the tests that hold the packed
//! pass to the burn modules) padded batches.

use std::path::Path;

use tokenizers::{Tokenizer, TruncationParams};

/// `tokenizer.json` with the settings sentence-transformers uses at inference.
pub struct SentenceTokenizer {
    inner: Tokenizer,
    max_len: usize,
}

impl SentenceTokenizer {
    /// Loads the tokenizer and truncates at `max_len` tokens (special tokens included).
    ///
    /// The file as packaged pads every input to 128 tokens; that padding is switched off here
    /// because the packed pass runs every sentence at its own length, which for the short node
    /// sentences (about 21 tokens) is roughly six times less work.
    pub fn from_file(path: &Path, max_len: usize) -> Result<Self, String> {
        let mut inner = Tokenizer::from_file(path).map_err(|e| e.to_string())?;
        inner.with_padding(None);
        inner
            .with_truncation(Some(TruncationParams {
                max_length: max_len,
                ..TruncationParams::default()
            }))
            .map_err(|e| e.to_string())?;
        Ok(Self { inner, max_len })
    }

    pub fn max_len(&self) -> usize {
        self.max_len
    }

    /// Token ids of one sentence with `[CLS]` and `[SEP]`, at most `max_len` of them.
    pub fn ids(&self, sentence: &str) -> Result<Vec<u32>, String> {
        let encoding = self
            .inner
            .encode(sentence, true)
            .map_err(|e| e.to_string())?;
        Ok(encoding.get_ids().to_vec())
    }
}

/// A batch padded on the right to its longest sequence, flattened row-major: what the burn
/// modules take, the reference `fast` is held to in its tests.
#[cfg(test)]
#[derive(Debug, PartialEq)]
pub struct PaddedBatch {
    pub ids: Vec<i64>,
    /// 1.0 for a real token, 0.0 for padding.
    pub mask: Vec<f32>,
    pub batch: usize,
    pub seq: usize,
}

/// Pads `rows` to the longest of them with `pad_id`.
#[cfg(test)]
pub fn pad_batch(rows: &[&[u32]], pad_id: u32) -> PaddedBatch {
    let seq = rows.iter().map(|r| r.len()).max().unwrap_or(0);
    let mut ids = Vec::with_capacity(rows.len() * seq);
    let mut mask = Vec::with_capacity(rows.len() * seq);
    for row in rows {
        ids.extend(row.iter().map(|&t| i64::from(t)));
        mask.extend(std::iter::repeat_n(1.0, row.len()));
        ids.extend(std::iter::repeat_n(i64::from(pad_id), seq - row.len()));
        mask.extend(std::iter::repeat_n(0.0, seq - row.len()));
    }
    PaddedBatch {
        ids,
        mask,
        batch: rows.len(),
        seq,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pads_to_the_longest_row() {
        let b = pad_batch(&[&[101, 7, 102], &[101, 102]], 0);
        assert_eq!((b.batch, b.seq), (2, 3));
        assert_eq!(b.ids, vec![101, 7, 102, 101, 102, 0]);
        assert_eq!(b.mask, vec![1.0, 1.0, 1.0, 1.0, 1.0, 0.0]);
    }
}
