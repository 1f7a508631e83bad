//! WIP placeholder until the RGCN pipeline lands; replaced at merge.

use std::path::PathBuf;

use super::trainer::{TrainError, Trainer, TrainingJob, TrainingOutput};

pub struct RgcnTrainer {
    #[allow(dead_code)]
    model_dir: PathBuf,
}

impl RgcnTrainer {
    pub fn new(model_dir: PathBuf) -> Self {
        Self { model_dir }
    }
}

impl Trainer for RgcnTrainer {
    fn train(&self, _job: TrainingJob<'_>) -> Result<TrainingOutput, TrainError> {
        Err(TrainError::Failed(
            "the RGCN pipeline is not wired yet".into(),
        ))
    }
}
