//! Background training: a queue of runs worked off by one dedicated thread (never on the
//! async runtime's workers), a schedule that files runs, and activation of a run's
//! selection, automatic or by an operator.

mod activation;
mod rgcn_trainer;
mod runner;
mod schedule;
mod trainer;

pub use activation::{ActivationError, activate, reject};
pub use rgcn_trainer::RgcnTrainer;
pub use runner::{Jobs, SubmitError};
pub use schedule::spawn_schedule;
pub use trainer::{TrainError, Trainer, TrainingJob, TrainingOutput};
