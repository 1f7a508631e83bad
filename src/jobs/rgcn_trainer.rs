//! The service's trainer: [`train_and_select`] with each sentence encoder loaded once (the
//! configured one at start, others on first use), and its cache kept across runs (the same
//! node sentences recur run after run).

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::trainer::{TrainError, Trainer, TrainingJob, TrainingOutput};
use crate::domain::{CpEmbedding, Encoder, RunPhase, RunProgress};
use crate::ml::encoder::{CachedEncoder, EncoderError, SentenceEncoder};
use crate::ml::run::{Progress, RunError, RunOutcome, TrainConfig, train_and_select};
use crate::ml::run_folder;

/// Progress is passed on every this many epochs (and at the last one).
const EPOCH_STRIDE: usize = 10;

pub struct RgcnTrainer {
    model_dir: PathBuf,
    runs_dir: PathBuf,
    /// One per encoder, so each text cache holds only its own encoder's vectors.
    encoders: Mutex<HashMap<Encoder, Arc<CachedEncoder>>>,
}

impl RgcnTrainer {
    /// `runs_dir` receives each run's artifact directory (weights, curves, report).
    pub fn new(model_dir: PathBuf, runs_dir: PathBuf) -> Self {
        Self {
            model_dir,
            runs_dir,
            encoders: Mutex::new(HashMap::new()),
        }
    }

    /// The encoder, loaded on first use, and how long loading it took if this call did; a
    /// missing model is retried on the next call, so fetching it fixes a running service
    /// without a restart.
    fn encoder(
        &self,
        kind: Encoder,
    ) -> Result<(Arc<CachedEncoder>, Option<Duration>), EncoderError> {
        let mut loaded = self.encoders.lock().expect("encoder lock");
        if let Some(encoder) = loaded.get(&kind) {
            return Ok((encoder.clone(), None));
        }
        let start = Instant::now();
        let encoder = Arc::new(CachedEncoder::new(SentenceEncoder::load_encoder(
            &self.model_dir,
            kind,
        )?));
        loaded.insert(kind, encoder.clone());
        Ok((encoder, Some(start.elapsed())))
    }
}

fn phase(phase: RunPhase) -> RunProgress {
    RunProgress {
        phase,
        ..RunProgress::default()
    }
}

impl Trainer for RgcnTrainer {
    /// The model's files, not the model: this runs in a request, and loading reads the whole
    /// model file (the training thread loads it: at start, or for the first run that needs it).
    fn check(&self, encoder: Encoder) -> Result<(), String> {
        if self
            .encoders
            .lock()
            .expect("encoder lock")
            .contains_key(&encoder)
        {
            return Ok(());
        }
        SentenceEncoder::check_encoder(&self.model_dir, encoder).map_err(|e| e.to_string())
    }

    fn prepare(&self, encoder: Encoder) {
        match self.encoder(encoder) {
            Ok((_, load)) => tracing::info!(
                encoder = encoder.as_str(),
                seconds = load.unwrap_or_default().as_secs_f64(),
                "sentence encoder loaded"
            ),
            // The runs that need it say so, with what to do.
            Err(e) => tracing::warn!(
                encoder = encoder.as_str(),
                "sentence encoder not loaded at start: {e}"
            ),
        }
    }

    fn train(&self, job: TrainingJob<'_>) -> Result<TrainingOutput, TrainError> {
        let (encoder, load) = self
            .encoder(job.encoder)
            .map_err(|e| TrainError::Failed(e.to_string()))?;
        let config = TrainConfig {
            epochs: job.epochs as usize,
            seed: job.seed,
            k: job.k as usize,
            trainings: job.runs as usize,
            encoder: job.encoder,
            wiring: job.wiring,
            ..TrainConfig::default()
        };
        let report_progress = job.progress;
        let mut on_progress = |p: Progress| match p {
            Progress::Preparing => report_progress(phase(RunPhase::Embedding)),
            Progress::Epoch {
                training,
                trainings,
                epoch,
                epochs,
                eval,
                ..
            } if epoch % EPOCH_STRIDE == 0 || epoch == epochs || epoch == 1 => {
                report_progress(RunProgress {
                    phase: RunPhase::Training,
                    training: training as u32 + 1,
                    trainings: trainings as u32,
                    epoch: epoch as u32,
                    epochs: epochs as u32,
                    loss: Some(eval.loss),
                    accuracy: Some(eval.accuracy),
                })
            }
            Progress::Epoch { .. } | Progress::TrainingDone { .. } => {}
            Progress::Selecting => report_progress(phase(RunPhase::Selecting)),
        };
        let outcome = train_and_select(
            job.patterns,
            encoder.as_ref(),
            &config,
            &mut on_progress,
            job.cancel,
        )
        .map_err(|e| match e {
            RunError::Cancelled => TrainError::Cancelled,
            other => TrainError::Failed(other.to_string()),
        })?;
        run_folder::write(&self.runs_dir, &job.run_id.to_string(), &outcome)
            .map_err(|e| TrainError::Failed(format!("writing the run folder: {e}")))?;

        let embeddings = job
            .patterns
            .iter()
            .zip(outcome.embeddings())
            .zip(&outcome.labels)
            .map(|((p, vector), &cluster)| CpEmbedding {
                cp: p.id,
                cluster: cluster as u32,
                vector,
            })
            .collect();
        let RunOutcome { report, plots, .. } = outcome;
        // A run lists loading the encoder only if it did: not when the service loaded it at
        // start, or an earlier run did.
        let load = load.map(|d| ("encoder_load_seconds".to_owned(), d.as_secs_f64()));
        let timings = load
            .into_iter()
            .chain([
                ("prepare_seconds".to_owned(), report.prepare_seconds),
                (
                    "train_seconds_per_training".to_owned(),
                    report.train_seconds,
                ),
            ])
            .collect();
        Ok(TrainingOutput {
            selected_cps: vec![report.selected.cp.id],
            report,
            embeddings,
            plots: vec![
                ("loss.svg".to_owned(), plots.loss),
                ("clusters.svg".to_owned(), plots.clusters),
            ],
            timings,
        })
    }
}
