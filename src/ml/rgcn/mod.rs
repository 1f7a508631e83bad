//! The paper's two-layer RGCN with the node-type objective (ARCHITECTURE.md, "Learning"):
//! `W_up` (6 → D, no bias) on cp nodes; RGCN(D → 8, mean per relation, root weight, bias);
//! ReLU; RGCN(8 → 8); linear 8 → 10; cross-entropy over all nodes; Adam, lr 1e-3.
//!
//! Training runs on [`FastRgcn`], a hand-written pass checked against the burn module
//! [`RgcnModule`] (see `fast/mod.rs` for why); weights are saved through the burn module.

mod fast;
mod params;
mod reference;

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use serde::Serialize;

pub use fast::{Adam, Ended, Eval, FastRgcn};
pub use params::{HIDDEN, Params, ROOT, SLABS, parameter_count};
pub use reference::{BatchTensors, RelationTensors, RgcnModule};

use crate::domain::recipe;
use crate::ml::graph::GraphBatch;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrainOptions {
    pub epochs: usize,
    pub lr: f32,
    pub seed: u64,
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            epochs: recipe::EPOCHS as usize,
            lr: recipe::LEARNING_RATE,
            seed: recipe::SEED,
        }
    }
}

/// One trained model and what it says about the graphs.
#[derive(Debug, Clone)]
pub struct Trained {
    pub seed: u64,
    pub params: Params,
    /// Loss and accuracy of each epoch's forward pass, before that epoch's update (what the
    /// reference and the paper's notebook print).
    pub curve: Vec<Eval>,
    /// Per graph, the mean of the second layer's node outputs under the final weights.
    pub embeddings: Vec<[f32; HIDDEN]>,
    /// Wall time of the epochs alone.
    pub seconds: f64,
    /// The epoch from which it ran on two threads: 1 if it began so, later if it took a core
    /// that came free ([`SpareCores`]).
    pub two_threads_from: Option<usize>,
    /// The epoch from which a training on two threads went on on one, because its second
    /// thread kept not running (the machine was busy elsewhere).
    pub alone_from: Option<usize>,
}

/// Cores that trainings may take as they come free: a training on one thread looks before
/// each epoch, and takes one to go on on two. (A run's last trainings would otherwise leave
/// the cores of the workers that have no training left idle.)
#[derive(Debug, Default)]
pub struct SpareCores(AtomicUsize);

impl SpareCores {
    pub fn new(cores: usize) -> Self {
        Self(AtomicUsize::new(cores))
    }

    /// `cores` more are free (a worker has no training left).
    pub fn add(&self, cores: usize) {
        self.0.fetch_add(cores, Ordering::AcqRel);
    }

    fn take(&self) -> bool {
        self.0
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| n.checked_sub(1))
            .is_ok()
    }
}

impl Trained {
    pub fn last(&self) -> Eval {
        self.curve.last().copied().unwrap_or(Eval {
            loss: f32::NAN,
            accuracy: f32::NAN,
        })
    }
}

/// Trains one model on the whole batch, on one thread. `on_epoch` sees each epoch (from 1)
/// and may stop the run by returning `Break`, in which case the result is `None`.
pub fn train(
    batch: &GraphBatch,
    options: &TrainOptions,
    on_epoch: &mut dyn FnMut(usize, Eval) -> ControlFlow<()>,
) -> Option<Trained> {
    train_on(batch, options, 1, on_epoch)
}

/// [`train`] on `threads` cores (one or two; more are not used). The result is the same
/// whatever the number.
pub fn train_on(
    batch: &GraphBatch,
    options: &TrainOptions,
    threads: usize,
    on_epoch: &mut dyn FnMut(usize, Eval) -> ControlFlow<()>,
) -> Option<Trained> {
    let spare = SpareCores::new(usize::from(threads >= 2));
    train_taking_cores(batch, options, &spare, on_epoch)
}

/// [`train`] on one thread, taking a second from `spare` as soon as there is one (at the
/// first epoch, if there is one then): the same result, sooner. A training that had to go on
/// alone (see [`Trained::alone_from`]) takes none again: the machine is busy elsewhere.
pub fn train_taking_cores(
    batch: &GraphBatch,
    options: &TrainOptions,
    spare: &SpareCores,
    on_epoch: &mut dyn FnMut(usize, Eval) -> ControlFlow<()>,
) -> Option<Trained> {
    let mut net = FastRgcn::new(batch);
    let mut params = Params::init(batch.dim, options.seed);
    let mut adam = Adam::new(&params, options.lr);
    let mut curve = Vec::with_capacity(options.epochs);
    let mut record = |epoch: usize, eval: Eval| {
        curve.push(eval);
        on_epoch(epoch, eval)
    };
    let start = Instant::now();
    let mut done = 0;
    let (mut two_threads_from, mut alone_from) = (None, None);
    let mut grads = params.zeros_like();
    while done < options.epochs {
        if two_threads_from.is_none() && spare.take() {
            two_threads_from = Some(done + 1);
            let before = done;
            let rest = options.epochs - done;
            let mut record_after = |epoch: usize, eval: Eval| record(before + epoch, eval);
            match net.train_on_two_threads(&mut params, &mut adam, rest, &mut record_after) {
                Ended::Stopped => return None,
                Ended::After(epochs) => done += epochs,
            }
            if done < options.epochs {
                alone_from = Some(done + 1);
            }
            continue;
        }
        let eval = net.forward(&params);
        net.backward(&params, &mut grads);
        adam.step(&mut params, &grads);
        done += 1;
        if record(done, eval).is_break() {
            return None;
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    net.forward(&params);
    let embeddings = graph_embeddings(batch, &net.layer2());
    Some(Trained {
        seed: options.seed,
        params,
        curve,
        embeddings,
        seconds,
        two_threads_from,
        alone_from,
    })
}

/// Mean of `node_out` (`[n][8]`) over each graph's nodes.
pub fn graph_embeddings(batch: &GraphBatch, node_out: &[f32]) -> Vec<[f32; HIDDEN]> {
    batch
        .offsets
        .windows(2)
        .map(|w| {
            let mut e = [0f32; HIDDEN];
            for i in w[0]..w[1] {
                for (a, v) in e.iter_mut().zip(&node_out[i * HIDDEN..(i + 1) * HIDDEN]) {
                    *a += v;
                }
            }
            let count = (w[1] - w[0]).max(1) as f32;
            e.map(|v| v / count)
        })
        .collect()
}
