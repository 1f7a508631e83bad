//! A text-keyed cache in front of the encoder: node sentences recur across CPs (755 node
//! sentences of the study's 209 CPs are 88 distinct texts).

use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, RwLock};

use super::{EncoderError, SentenceEncoder};

/// About 100 MB of 384-d vectors. When full the cache is emptied rather than evicting one
/// entry at a time: simple, bounded, and the working set (a few hundred texts) refills at once.
pub const DEFAULT_CAPACITY: usize = 65_536;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CacheStats {
    pub hits: u64,
    pub misses: u64,
    pub entries: usize,
}

/// [`SentenceEncoder`] with a cache; `Send + Sync`, shareable behind an `Arc`.
///
/// Forward passes are serialised by a mutex: burn already spreads one pass over all cores,
/// so running two at once only makes both slower. Cache hits never wait for it.
pub struct CachedEncoder {
    encoder: Mutex<SentenceEncoder>,
    cache: RwLock<HashMap<String, Arc<[f32]>>>,
    capacity: usize,
    name: String,
    dim: usize,
    hits: AtomicU64,
    misses: AtomicU64,
}

impl std::fmt::Debug for CachedEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CachedEncoder")
            .field("name", &self.name)
            .field("dim", &self.dim)
            .field("stats", &self.stats())
            .finish_non_exhaustive()
    }
}

impl CachedEncoder {
    pub fn new(encoder: SentenceEncoder) -> Self {
        Self::with_capacity(encoder, DEFAULT_CAPACITY)
    }

    pub fn with_capacity(encoder: SentenceEncoder, capacity: usize) -> Self {
        Self {
            name: encoder.model_name().to_owned(),
            dim: encoder.dim(),
            encoder: Mutex::new(encoder),
            cache: RwLock::new(HashMap::new()),
            capacity: capacity.max(1),
            hits: AtomicU64::new(0),
            misses: AtomicU64::new(0),
        }
    }

    /// `SentenceEncoder::load` wrapped in a cache.
    pub fn load(dir: &Path) -> Result<Self, EncoderError> {
        SentenceEncoder::load(dir).map(Self::new)
    }

    pub fn dim(&self) -> usize {
        self.dim
    }

    pub fn model_name(&self) -> &str {
        &self.name
    }

    pub fn stats(&self) -> CacheStats {
        CacheStats {
            hits: self.hits.load(Ordering::Relaxed),
            misses: self.misses.load(Ordering::Relaxed),
            entries: self.cache.read().unwrap_or_else(|e| e.into_inner()).len(),
        }
    }

    /// One vector per sentence, in input order; only texts not seen before reach the model,
    /// each once however often it occurs in `sentences`.
    ///
    /// A cached vector may differ from a fresh `SentenceEncoder::encode` of the same text in
    /// the last bits, because the batch it was computed in had other padding; repeated calls
    /// here return the stored vector, so they are bit-identical.
    pub fn encode(&self, sentences: &[&str]) -> Result<Vec<Vec<f32>>, EncoderError> {
        let mut found: HashMap<&str, Arc<[f32]>> = HashMap::new();
        let mut missing: Vec<&str> = Vec::new();
        {
            let cache = self.cache.read().unwrap_or_else(|e| e.into_inner());
            let mut seen = HashSet::new();
            for &s in sentences {
                if !seen.insert(s) {
                    continue;
                }
                match cache.get(s) {
                    Some(v) => {
                        found.insert(s, Arc::clone(v));
                    }
                    None => missing.push(s),
                }
            }
        }
        self.misses
            .fetch_add(missing.len() as u64, Ordering::Relaxed);
        self.hits
            .fetch_add((sentences.len() - missing.len()) as u64, Ordering::Relaxed);

        if !missing.is_empty() {
            let fresh = self
                .encoder
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .encode(&missing)?;
            let mut cache = self.cache.write().unwrap_or_else(|e| e.into_inner());
            if cache.len() + missing.len() > self.capacity {
                cache.clear();
            }
            for (s, v) in missing.into_iter().zip(fresh) {
                // Another thread may have stored this text meanwhile: keep its vector so
                // every caller sees the same one.
                let v = Arc::clone(cache.entry(s.to_owned()).or_insert_with(|| v.into()));
                found.insert(s, v);
            }
        }
        Ok(sentences.iter().map(|s| found[s].to_vec()).collect())
    }

    /// Forgets every stored vector (after the model changed, or for a cold-cache measurement).
    pub fn clear(&self) {
        self.cache
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .clear();
    }

    /// One sentence through the cache.
    pub fn encode_one(&self, sentence: &str) -> Result<Vec<f32>, EncoderError> {
        Ok(self.encode(&[sentence])?.pop().unwrap_or_default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cached_encoder_is_shareable_across_threads() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<CachedEncoder>();
    }
}
