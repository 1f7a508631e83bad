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
    /// The epoch from which a training begun on two threads went on on one, because its
    /// second thread kept not running (the machine was busy elsewhere).
    pub alone_from: Option<usize>,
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
    let mut alone_from = None;
    if threads >= 2 {
        match net.train_on_two_threads(&mut params, &mut adam, options.epochs, &mut record) {
            Ended::Stopped => return None,
            Ended::After(epochs) => done = epochs,
        }
        if done < options.epochs {
            alone_from = Some(done + 1);
        }
    }
    let mut grads = params.zeros_like();
    for epoch in done + 1..=options.epochs {
        let eval = net.forward(&params);
        net.backward(&params, &mut grads);
        adam.step(&mut params, &grads);
        if record(epoch, eval).is_break() {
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
