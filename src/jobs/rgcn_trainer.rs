//! The service's trainer: [`train_and_select`] with each sentence encoder loaded once, on first
//! use, and its cache kept across runs (the same node sentences recur run after run).

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use super::trainer::{TrainError, Trainer, TrainingJob, TrainingOutput};
use crate::domain::{CpEmbedding, Encoder, RunProgress};
use crate::ml::encoder::{CachedEncoder, EncoderError, SentenceEncoder};
use crate::ml::run::{Progress, RunError, TrainConfig, train_and_select};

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

    /// The encoder, loaded on first use; a missing model is retried on the next call, so
    /// fetching it fixes a running service without a restart.
    fn encoder(&self, kind: Encoder) -> Result<Arc<CachedEncoder>, EncoderError> {
        let mut loaded = self.encoders.lock().expect("encoder lock");
        if let Some(encoder) = loaded.get(&kind) {
            return Ok(encoder.clone());
        }
        let encoder = Arc::new(CachedEncoder::new(SentenceEncoder::load_encoder(
            &self.model_dir,
            kind,
        )?));
        loaded.insert(kind, encoder.clone());
        Ok(encoder)
    }
}

fn phase(name: &str) -> RunProgress {
    RunProgress {
        phase: name.to_owned(),
        ..RunProgress::default()
    }
}

impl Trainer for RgcnTrainer {
    fn check(&self, encoder: Encoder) -> Result<(), String> {
        self.encoder(encoder).map(|_| ()).map_err(|e| e.to_string())
    }

    fn train(&self, job: TrainingJob<'_>) -> Result<TrainingOutput, TrainError> {
        let encoder = self
            .encoder(job.encoder)
            .map_err(|e| TrainError::Failed(e.to_string()))?;
        let config = TrainConfig {
            epochs: job.epochs as usize,
            seed: job.seed,
            k: job.k as usize,
            runs: job.runs as usize,
            encoder: job.encoder,
            ..TrainConfig::default()
        };
        let report_progress = job.progress;
        let mut on_progress = |p: Progress| match p {
            Progress::Preparing => report_progress(phase("embedding")),
            Progress::Epoch {
                run,
                runs,
                epoch,
                epochs,
                eval,
                ..
            } if epoch % EPOCH_STRIDE == 0 || epoch == epochs || epoch == 1 => {
                report_progress(RunProgress {
                    phase: "training".into(),
                    training: run as u32 + 1,
                    trainings: runs as u32,
                    epoch: epoch as u32,
                    epochs: epochs as u32,
                    loss: Some(eval.loss),
                    accuracy: Some(eval.accuracy),
                })
            }
            Progress::Epoch { .. } | Progress::RunDone { .. } => {}
            Progress::Selecting => report_progress(phase("selecting")),
        };
        let report = train_and_select(
            job.patterns,
            encoder.as_ref(),
            &config,
            Some(&self.runs_dir),
            &mut on_progress,
            job.cancel,
        )
        .map_err(|e| match e {
            RunError::Cancelled => TrainError::Cancelled,
            other => TrainError::Failed(other.to_string()),
        })?;

        let mut plots = Vec::new();
        if let Some(dir) = &report.dir {
            for (file, name) in [("loss.svg", "loss.svg"), ("tsne.svg", "clusters.svg")] {
                let svg = std::fs::read_to_string(dir.join(file))
                    .map_err(|e| TrainError::Failed(format!("reading the run's {file}: {e}")))?;
                plots.push((name.to_owned(), svg));
            }
        }
        let embeddings = job
            .patterns
            .iter()
            .zip(&report.embeddings)
            .zip(&report.labels)
            .map(|((p, vector), &cluster)| CpEmbedding {
                cp: p.id,
                cluster: cluster as u32,
                vector: vector.clone(),
            })
            .collect();
        let timings = vec![
            ("prepare_seconds".to_owned(), report.prepare_seconds),
            (
                "train_seconds_per_training".to_owned(),
                report.train_seconds,
            ),
        ];
        let selected_cps = vec![report.selected.cp.id];
        let mut document = serde_json::to_value(&report)
            .map_err(|e| TrainError::Failed(format!("serializing the report: {e}")))?;
        // The per-epoch curves, labels and vectors stay in the run directory and the plots;
        // the API's run document keeps the numbers a reader compares.
        if let Some(object) = document.as_object_mut() {
            object.remove("labels");
            object.remove("embeddings");
            if let Some(runs) = object.get_mut("runs").and_then(|r| r.as_array_mut()) {
                for run in runs.iter_mut().filter_map(|r| r.as_object_mut()) {
                    for bulky in ["loss", "accuracy", "labels"] {
                        run.remove(bulky);
                    }
                }
            }
        }
        Ok(TrainingOutput {
            report: document,
            selected_cps,
            embeddings,
            plots,
            timings,
        })
    }
}
