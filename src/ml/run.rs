//! One training run end to end: CPs → graphs → N seeded trainings → clusters → selection.
//! Synchronous; the caller supplies progress and cancellation (the service runs this on a
//! worker thread). Nothing here touches the disk: [`RunOutcome`] holds the document, the
//! plots and the weights, and [`super::run_folder`] writes them where the caller says.
//!
//! Words: a *run* is one call (a `TrainingRun` in the service); it does one *training* per
//! *seed*, and the consensus rule combines the trainings' clusterings.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::{Duration, Instant};

use serde::Serialize;
use uuid::Uuid;

use crate::domain::{Encoder, Pattern, PatternContent, recipe};
use crate::ml::encoder::EncoderError;
use crate::ml::graph::{GraphBatch, TextEmbedder, Wiring, action_sentence, situation_sentence};
use crate::ml::plot;
use crate::ml::rgcn::{
    Eval, SpareCores, TrainOptions, Trained, parameter_count, train_taking_cores,
};
use crate::ml::selection::{
    ClusterSummary, CpFacts, consensus_pick, kmeans, paper_pick, summarize, tsne,
};

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainConfig {
    pub epochs: usize,
    /// Base seed; training i trains with [`training_seed`]`(seed, i)`.
    pub seed: u64,
    pub k: usize,
    /// Trainings for the consensus; 1 means the paper's rule on one training.
    pub trainings: usize,
    pub wiring: Wiring,
    /// Which encoder's vectors the run is given (recorded in its report).
    pub encoder: Encoder,
    pub lr: f32,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            epochs: recipe::EPOCHS as usize,
            seed: recipe::SEED,
            k: recipe::K as usize,
            trainings: recipe::RUNS as usize,
            wiring: Wiring::Correct,
            encoder: Encoder::Minilm,
            lr: recipe::LEARNING_RATE,
        }
    }
}

/// The seeded trainings, on as many threads as there are cores (they share nothing but the
/// batch), in seed order; a training takes a second core when one is free, from the start
/// or once a worker has no training left (the same result, sooner). Progress reaches
/// `progress` on the calling thread, so the trainings of one run interleave there. Each
/// training stops at its next epoch once `cancel` is set, and a cancel set by then, even
/// after the last epoch, cancels the run. The threads, and a training's second thread,
/// inherit the caller's scheduling policy (the service's idle priority).
///
/// The worker that ends training 0 also lays out its embeddings for the t-SNE plot (~0.3 s
/// on the study CPs) before it takes the next training: with more trainings than cores the
/// last round leaves a core idle, which the layout would otherwise not use, since it would
/// wait for every training. The layout cannot be interrupted, so it runs on a thread of its
/// own that the worker waits for: a cancel does not wait for it, and the thread ends by
/// itself.
fn train_in_parallel(
    batch: &GraphBatch,
    config: &TrainConfig,
    seeds: &[u64],
    progress: &mut dyn FnMut(Progress),
    cancel: &AtomicBool,
) -> Result<(Vec<Trained>, Layout), RunError> {
    let trainings = seeds.len();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = cores.min(trainings);
    // Cores no worker takes, then those of the workers with no training left.
    let spare = SpareCores::new(cores - threads);
    let next = AtomicUsize::new(0);
    let (sender, events) = mpsc::channel();
    let mut layout = None;
    let done: Vec<(usize, Option<Trained>)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                let sender = sender.clone();
                let (next, spare) = (&next, &spare);
                scope.spawn(move || {
                    let mut mine = Vec::new();
                    let mut layout = None;
                    loop {
                        let training = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&seed) = seeds.get(training) else {
                            spare.add(1);
                            return (mine, layout);
                        };
                        let options = TrainOptions {
                            epochs: config.epochs,
                            lr: config.lr,
                            seed,
                        };
                        let epochs = config.epochs;
                        let result =
                            train_taking_cores(batch, &options, spare, &mut |epoch, eval| {
                                // The receiver lives until every worker has ended.
                                let _ = sender.send(Progress::Epoch {
                                    training,
                                    trainings,
                                    seed,
                                    epoch,
                                    epochs,
                                    eval,
                                });
                                if cancel.load(Ordering::Relaxed) {
                                    std::ops::ControlFlow::Break(())
                                } else {
                                    std::ops::ControlFlow::Continue(())
                                }
                            });
                        if let Some(t) = &result {
                            let _ = sender.send(Progress::TrainingDone {
                                training,
                                seed,
                                eval: t.last(),
                                seconds: t.seconds,
                            });
                        }
                        if let (0, Some(first)) = (training, &result) {
                            let points: Vec<Vec<f32>> =
                                first.embeddings.iter().map(|e| e.to_vec()).collect();
                            let seed = first.seed;
                            let (sender, receiver) = mpsc::channel();
                            std::thread::spawn(move || sender.send(tsne(&points, seed)));
                            layout = loop {
                                match receiver.recv_timeout(Duration::from_millis(10)) {
                                    Ok(done) => break Some(done),
                                    Err(RecvTimeoutError::Timeout)
                                        if !cancel.load(Ordering::Relaxed) => {}
                                    Err(RecvTimeoutError::Timeout) => break None,
                                    Err(RecvTimeoutError::Disconnected) => {
                                        panic!("the t-SNE layout's thread panicked")
                                    }
                                }
                            };
                        }
                        // A cancel seen only while waiting for the layout also ends the
                        // worker, rather than starting a training to stop at its first epoch.
                        let cancelled = result.is_none() || cancel.load(Ordering::Relaxed);
                        mine.push((training, result));
                        if cancelled {
                            return (mine, layout);
                        }
                    }
                })
            })
            .collect();
        drop(sender);
        for event in events {
            progress(event);
        }
        let mut done = Vec::new();
        for worker in workers {
            let (mine, theirs) = worker
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            done.extend(mine);
            layout = layout.take().or(theirs);
        }
        done
    });
    // Progress is handled after the fact, so a cancel it set may come after the last epoch.
    if cancel.load(Ordering::Relaxed) {
        return Err(RunError::Cancelled);
    }
    let mut by_training: Vec<Option<Trained>> = (0..trainings).map(|_| None).collect();
    for (training, result) in done {
        by_training[training] = result;
    }
    let trained = by_training
        .into_iter()
        .map(|t| t.ok_or(RunError::Cancelled))
        .collect::<Result<_, _>>()?;
    Ok((trained, layout.ok_or(RunError::Cancelled)?))
}

/// A t-SNE layout: one point per CP.
type Layout = Vec<[f32; 2]>;

/// Training 0 uses the base seed itself (so a one-training run equals a plain `--seed S`
/// training); later ones a SplitMix64 mix of (base, i), so different base seeds share none.
pub fn training_seed(base: u64, i: usize) -> u64 {
    if i == 0 {
        return base;
    }
    let mut z = base ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) % 1_000_000
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress {
    /// Building graphs and embedding their sentences.
    Preparing,
    Epoch {
        /// From 0.
        training: usize,
        trainings: usize,
        seed: u64,
        epoch: usize,
        epochs: usize,
        eval: Eval,
    },
    TrainingDone {
        training: usize,
        seed: u64,
        eval: Eval,
        seconds: f64,
    },
    Selecting,
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("no active CPs to train on")]
    NoPatterns,
    #[error(transparent)]
    Encoder(#[from] EncoderError),
    #[error("cancelled")]
    Cancelled,
}

/// A CP as the report names it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CpRef {
    pub id: Uuid,
    pub cp_num: Option<u32>,
    /// The CP's text: situation, then each step's actions (what "the same kind" means).
    pub kind: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeedPick {
    pub seed: u64,
    pub cp: CpRef,
    pub cluster: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PickFrequency {
    pub kind: String,
    pub count: usize,
}

/// One training's numbers and its pick under the paper's rule.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainingSummary {
    pub seed: u64,
    pub final_loss: f32,
    pub final_accuracy: f32,
    pub train_seconds: f64,
    /// The epoch from which it ran on two cores (none: on one throughout), and the one from
    /// which it went back to one because the machine was busy elsewhere.
    pub two_threads_from: Option<usize>,
    pub alone_from: Option<usize>,
    pub clusters: Vec<ClusterSummary>,
    pub pick: SeedPick,
}

#[derive(Debug, Clone, Serialize)]
pub struct Selected {
    pub cp: Pattern,
    pub cluster: ClusterSummary,
    /// `consensus` or `paper`.
    pub rule: &'static str,
}

/// A run's document: what the API's run `result` and `cpmem train --json` show, and the
/// run folder's `report.json`. Per-epoch curves, labels and vectors are in [`RunOutcome`].
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    pub config: TrainConfig,
    pub seeds: Vec<u64>,
    pub parameters: usize,
    pub dim: usize,
    pub graphs: usize,
    pub nodes: usize,
    pub labelled_edges: usize,
    pub messages: usize,
    pub epochs: usize,
    /// Of the first training.
    pub final_loss: f32,
    pub final_accuracy: f32,
    /// Mean wall time of one training (epochs only, no encoding).
    pub train_seconds: f64,
    pub prepare_seconds: f64,
    /// The tables of the rule that selected: the consensus clusters, or training 0's.
    pub clusters: Vec<ClusterSummary>,
    pub per_seed_picks: Vec<SeedPick>,
    pub pick_frequencies: Vec<PickFrequency>,
    pub selected: Selected,
    pub trainings: Vec<TrainingSummary>,
    pub cps: Vec<CpRef>,
}

/// The run's two plots, as SVG text.
#[derive(Debug, Clone)]
pub struct RunPlots {
    /// The first training's loss and accuracy per epoch.
    pub loss: String,
    /// t-SNE of the first training's embeddings by cluster, the selected CP ringed.
    pub clusters: String,
}

/// Everything a run found.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub report: RunReport,
    /// Each training in seed order: curves, weights and per-CP embeddings.
    pub trainings: Vec<Trained>,
    /// Per training, per CP (input order): its cluster under that training's k-means.
    pub training_labels: Vec<Vec<usize>>,
    /// Per CP (input order): its cluster under the selecting rule.
    pub labels: Vec<usize>,
    pub plots: RunPlots,
}

impl RunOutcome {
    /// Per CP (input order): the first training's graph embedding.
    pub fn embeddings(&self) -> Vec<Vec<f32>> {
        self.trainings[0]
            .embeddings
            .iter()
            .map(|e| e.to_vec())
            .collect()
    }
}

/// The text that identifies a CP's kind.
pub fn cp_kind(p: &PatternContent) -> String {
    let mut s = format!("situation: {}", situation_sentence(p).trim_end());
    for (k, step) in p.steps.iter().enumerate() {
        for (who, a) in [("human", &step.human), ("robot", &step.robot)] {
            if let Some(a) = a {
                s.push_str(&format!(" | {who} {k}: {}", action_sentence(a).trim_end()));
            }
        }
    }
    s
}

fn facts(p: &PatternContent, batch: &GraphBatch, g: usize) -> CpFacts {
    let o = p.outcome;
    CpFacts {
        success: o.is_some_and(|o| o.success),
        time_elapsed: o.map_or(0.0, |o| f64::from(o.time_elapsed)),
        remaining_rocks: o.map_or(0.0, |o| f64::from(o.remaining_rocks)),
        victim_harm: o.map_or(0.0, |o| f64::from(o.victim_harm)),
        action_edges: batch.action_edge_counts(g),
    }
}

/// Trains `config.trainings` models on `patterns`, clusters and selects. `progress` is called
/// from this thread; setting `cancel` stops the run at the next epoch with
/// [`RunError::Cancelled`].
pub fn train_and_select(
    patterns: &[Pattern],
    embedder: &dyn TextEmbedder,
    config: &TrainConfig,
    progress: &mut dyn FnMut(Progress),
    cancel: &AtomicBool,
) -> Result<RunOutcome, RunError> {
    if patterns.is_empty() {
        return Err(RunError::NoPatterns);
    }
    progress(Progress::Preparing);
    let prepare = Instant::now();
    let contents: Vec<&PatternContent> = patterns.iter().map(|p| &p.content).collect();
    let batch = GraphBatch::build(&contents, embedder, config.wiring)?;
    let prepare_seconds = prepare.elapsed().as_secs_f64();
    let facts: Vec<CpFacts> = contents
        .iter()
        .enumerate()
        .map(|(g, p)| facts(p, &batch, g))
        .collect();
    let cps: Vec<CpRef> = patterns
        .iter()
        .map(|p| CpRef {
            id: p.id,
            cp_num: p.content.cp_num,
            kind: cp_kind(&p.content),
        })
        .collect();

    let trainings = config.trainings.max(1);
    let seeds: Vec<u64> = (0..trainings)
        .map(|i| training_seed(config.seed, i))
        .collect();
    let (trained, layout) = train_in_parallel(&batch, config, &seeds, progress, cancel)?;

    progress(Progress::Selecting);
    let mut summaries = Vec::with_capacity(trainings);
    let mut training_labels = Vec::with_capacity(trainings);
    for t in &trained {
        let points: Vec<Vec<f32>> = t.embeddings.iter().map(|e| e.to_vec()).collect();
        let (labels, centroids) = kmeans(&points, config.k, t.seed);
        let table = summarize(&labels, centroids.len(), &facts);
        let (pick, cluster) =
            paper_pick(&points, &table, &centroids).expect("a non-empty cluster exists");
        summaries.push(TrainingSummary {
            seed: t.seed,
            final_loss: t.last().loss,
            final_accuracy: t.last().accuracy,
            train_seconds: t.seconds,
            two_threads_from: t.two_threads_from,
            alone_from: t.alone_from,
            clusters: table,
            pick: SeedPick {
                seed: t.seed,
                cp: cps[pick].clone(),
                cluster,
            },
        });
        training_labels.push(labels);
    }
    let (clusters, pick, cluster, rule, labels) = if trainings == 1 {
        let s = &summaries[0];
        let pick = cps.iter().position(|c| c.id == s.pick.cp.id).unwrap_or(0);
        (
            s.clusters.clone(),
            pick,
            s.pick.cluster,
            "paper",
            training_labels[0].clone(),
        )
    } else {
        let (labels, table, pick, cluster) =
            consensus_pick(&training_labels, config.k, &facts).expect("a non-empty cluster exists");
        (table, pick, cluster, "consensus", labels)
    };
    let per_seed_picks: Vec<SeedPick> = summaries.iter().map(|s| s.pick.clone()).collect();
    let mut pick_frequencies: Vec<PickFrequency> = Vec::new();
    for p in &per_seed_picks {
        match pick_frequencies.iter_mut().find(|f| f.kind == p.cp.kind) {
            Some(f) => f.count += 1,
            None => pick_frequencies.push(PickFrequency {
                kind: p.cp.kind.clone(),
                count: 1,
            }),
        }
    }
    pick_frequencies.sort_by(|a, b| b.count.cmp(&a.count).then(a.kind.cmp(&b.kind)));

    let report = RunReport {
        config: config.clone(),
        seeds,
        parameters: parameter_count(batch.dim),
        dim: batch.dim,
        graphs: batch.graphs(),
        nodes: batch.nodes.len(),
        labelled_edges: batch.edges.len(),
        messages: batch.messages().len(),
        epochs: config.epochs,
        final_loss: summaries[0].final_loss,
        final_accuracy: summaries[0].final_accuracy,
        train_seconds: summaries.iter().map(|s| s.train_seconds).sum::<f64>() / trainings as f64,
        prepare_seconds,
        selected: Selected {
            cp: patterns[pick].clone(),
            cluster: clusters[cluster].clone(),
            rule,
        },
        clusters,
        per_seed_picks,
        pick_frequencies,
        trainings: summaries,
        cps,
    };
    let plots = draw_plots(&report, &trained[0], &layout, &labels, pick);
    Ok(RunOutcome {
        report,
        trainings: trained,
        training_labels,
        labels,
        plots,
    })
}

fn draw_plots(
    report: &RunReport,
    first: &Trained,
    layout: &[[f32; 2]],
    labels: &[usize],
    pick: usize,
) -> RunPlots {
    let curve = |f: fn(&Eval) -> f32| first.curve.iter().map(f).collect::<Vec<f32>>();
    let title = format!(
        "RGCN training, seed {}, {} wiring, {} epochs",
        first.seed,
        report.config.wiring.as_str(),
        report.epochs
    );
    let loss = plot::curve_svg(&curve(|e| e.loss), &curve(|e| e.accuracy), &title);
    let k = labels.iter().max().map_or(0, |m| m + 1);
    let title = format!(
        "t-SNE of the graph embeddings (seed {}), {k} clusters, {} rule",
        first.seed, report.selected.rule
    );
    let legend: Vec<plot::ClusterLegend> = (0..k)
        .map(|c| {
            let summary = report.clusters.iter().find(|s| s.cluster == c);
            plot::ClusterLegend {
                size: summary.map_or(0, |s| s.size),
                success_rate: summary.map_or(0.0, |s| s.success_rate),
            }
        })
        .collect();
    let chosen = &report.selected.cp;
    let name = match chosen.content.cp_num {
        Some(n) => format!("CP {n}: {}", chosen.content.name.as_str()),
        None => chosen.content.name.as_str().to_owned(),
    };
    let clusters = plot::tsne_svg(layout, labels, &legend, Some((pick, &name)), &title);
    RunPlots { loss, clusters }
}
