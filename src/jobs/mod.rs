//! Training runs: a queue looked after on the runtime whose runs train on one dedicated
//! thread (never on the async runtime's workers), a schedule that files runs, a run in the
//! foreground for `cpmem train`, and activation of a run's selection, automatic or by an
//! operator.

mod activation;
mod foreground;
mod rgcn_trainer;
mod runner;
mod schedule;
mod trainer;

pub use activation::{ActivationError, activate, reject};
pub use foreground::ForegroundRun;
pub use rgcn_trainer::RgcnTrainer;
pub use runner::{Jobs, SubmitError};
pub use schedule::spawn_schedule;
pub use trainer::{TrainError, Trainer, TrainingJob, TrainingOutput};
