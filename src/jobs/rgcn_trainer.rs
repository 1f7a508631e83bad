//! The service's trainer: the RGCN pipeline with the sentence encoder loaded once and its
//! cache kept across runs (the same node sentences recur run after run).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use super::trainer::{TrainError, Trainer, TrainingJob, TrainingOutput};
use crate::ml::encoder::{CachedEncoder, EncoderError, SentenceEncoder};

pub struct RgcnTrainer {
    model_dir: PathBuf,
    encoder: Mutex<Option<Arc<CachedEncoder>>>,
}

impl RgcnTrainer {
    pub fn new(model_dir: PathBuf) -> Self {
        Self {
            model_dir,
            encoder: Mutex::new(None),
        }
    }

    /// The encoder, loaded on first use; a missing model is retried on the next call, so
    /// fetching it fixes a running service without a restart.
    fn encoder(&self) -> Result<Arc<CachedEncoder>, EncoderError> {
        let mut slot = self.encoder.lock().expect("encoder lock");
        if let Some(encoder) = slot.as_ref() {
            return Ok(encoder.clone());
        }
        let encoder = Arc::new(CachedEncoder::new(SentenceEncoder::load(&self.model_dir)?));
        *slot = Some(encoder.clone());
        Ok(encoder)
    }
}

impl Trainer for RgcnTrainer {
    fn check(&self) -> Result<(), String> {
        self.encoder().map(|_| ()).map_err(|e| e.to_string())
    }

    fn train(&self, _job: TrainingJob<'_>) -> Result<TrainingOutput, TrainError> {
        let _encoder = self
            .encoder()
            .map_err(|e| TrainError::Failed(e.to_string()))?;
        Err(TrainError::Failed(
            "the RGCN pipeline is not wired yet".into(),
        ))
    }
}
