//! One training run end to end: CPs → graphs → N seeded trainings → clusters → selection,
//! recorded in a run directory. Synchronous; the caller supplies progress and cancellation
//! (the jobs API runs this on a worker thread).
//!
//! A run directory (`<data_dir>/runs/<run-id>/`) holds `config.json`, `report.json` (seeds,
//! CP ids, per-run curves, tables, picks, selection, timings), `curves.csv`, `loss.svg`,
//! `tsne.svg` and `weights/seed-<s>.bpk` (burn's `save_file` of the RGCN module).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use burn::module::Module;
use serde::Serialize;
use uuid::Uuid;

use crate::domain::{Encoder, Pattern, PatternContent};
use crate::ml::encoder::EncoderError;
use crate::ml::graph::{GraphBatch, TextEmbedder, Wiring, action_sentence, situation_sentence};
use crate::ml::rgcn::{Eval, RgcnModule, TrainOptions, Trained, parameter_count, train};
use crate::ml::selection::{
    ClusterSummary, CpFacts, consensus_pick, kmeans, paper_pick, summarize, tsne,
};
use crate::ml::{cpu_device, plot};

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainConfig {
    pub epochs: usize,
    /// Base seed; run i trains with [`run_seed`]`(seed, i)`.
    pub seed: u64,
    pub k: usize,
    /// Trainings for the consensus; 1 means the paper's rule on one run.
    pub runs: usize,
    pub wiring: Wiring,
    /// Which encoder's vectors the run is given (recorded in its report).
    pub encoder: Encoder,
    pub lr: f32,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            epochs: 2000,
            seed: 0,
            k: 5,
            runs: 5,
            wiring: Wiring::Correct,
            encoder: Encoder::Minilm,
            lr: 1e-3,
        }
    }
}

/// Run 0 uses the base seed itself (so one run equals a plain `--seed S` training); later
/// runs a SplitMix64 mix of (base, i), so different base seeds share no runs.
pub fn run_seed(base: u64, i: usize) -> u64 {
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
        run: usize,
        runs: usize,
        seed: u64,
        epoch: usize,
        epochs: usize,
        eval: Eval,
    },
    /// A training finished.
    RunDone {
        run: usize,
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
    #[error("writing the run directory: {0}")]
    Io(#[from] std::io::Error),
    #[error("saving artifacts: {0}")]
    Artifact(String),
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

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    pub seed: u64,
    pub final_loss: f32,
    pub final_accuracy: f32,
    pub train_seconds: f64,
    pub loss: Vec<f32>,
    pub accuracy: Vec<f32>,
    pub labels: Vec<usize>,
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

#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    pub run_id: String,
    pub config: TrainConfig,
    pub seeds: Vec<u64>,
    pub parameters: usize,
    pub dim: usize,
    pub graphs: usize,
    pub nodes: usize,
    pub labelled_edges: usize,
    pub messages: usize,
    pub epochs: usize,
    /// Of the first run.
    pub final_loss: f32,
    pub final_accuracy: f32,
    /// Mean wall time of one training (epochs only, no encoding).
    pub train_seconds: f64,
    pub prepare_seconds: f64,
    /// The tables of the rule that selected: the consensus clusters, or run 0's.
    pub clusters: Vec<ClusterSummary>,
    pub per_seed_picks: Vec<SeedPick>,
    pub pick_frequencies: Vec<PickFrequency>,
    pub selected: Selected,
    pub runs: Vec<RunSummary>,
    pub cps: Vec<CpRef>,
    /// Per CP (input order): its cluster under the selecting rule.
    pub labels: Vec<usize>,
    /// Per CP (input order): the first training's graph embedding.
    pub embeddings: Vec<Vec<f32>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dir: Option<PathBuf>,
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

/// Trains `config.runs` models on `patterns`, clusters and selects; writes the run directory
/// under `runs_dir` when given. `progress` is called from this thread; setting `cancel` stops
/// the run at the next epoch with [`RunError::Cancelled`] and leaves no run directory.
pub fn train_and_select(
    patterns: &[Pattern],
    embedder: &dyn TextEmbedder,
    config: &TrainConfig,
    runs_dir: Option<&Path>,
    progress: &mut dyn FnMut(Progress),
    cancel: &AtomicBool,
) -> Result<RunReport, RunError> {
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

    let runs = config.runs.max(1);
    let seeds: Vec<u64> = (0..runs).map(|i| run_seed(config.seed, i)).collect();
    let mut trained: Vec<Trained> = Vec::with_capacity(runs);
    for (run, &seed) in seeds.iter().enumerate() {
        let options = TrainOptions {
            epochs: config.epochs,
            lr: config.lr,
            seed,
        };
        let epochs = config.epochs;
        let result = train(&batch, &options, &mut |epoch, eval| {
            progress(Progress::Epoch {
                run,
                runs,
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
        let t = result.ok_or(RunError::Cancelled)?;
        progress(Progress::RunDone {
            run,
            seed,
            eval: t.last(),
            seconds: t.seconds,
        });
        trained.push(t);
    }

    progress(Progress::Selecting);
    let mut summaries = Vec::with_capacity(runs);
    for t in &trained {
        let points: Vec<Vec<f32>> = t.embeddings.iter().map(|e| e.to_vec()).collect();
        let (labels, centroids) = kmeans(&points, config.k, t.seed);
        let table = summarize(&labels, centroids.len(), &facts);
        let (pick, cluster) =
            paper_pick(&points, &table, &centroids).expect("a non-empty cluster exists");
        summaries.push(RunSummary {
            seed: t.seed,
            final_loss: t.last().loss,
            final_accuracy: t.last().accuracy,
            train_seconds: t.seconds,
            loss: t.curve.iter().map(|e| e.loss).collect(),
            accuracy: t.curve.iter().map(|e| e.accuracy).collect(),
            labels,
            clusters: table,
            pick: SeedPick {
                seed: t.seed,
                cp: cps[pick].clone(),
                cluster,
            },
        });
    }
    let (clusters, pick, cluster, rule, labels) = if runs == 1 {
        let s = &summaries[0];
        let pick = cps.iter().position(|c| c.id == s.pick.cp.id).unwrap_or(0);
        (
            s.clusters.clone(),
            pick,
            s.pick.cluster,
            "paper",
            s.labels.clone(),
        )
    } else {
        let all: Vec<Vec<usize>> = summaries.iter().map(|s| s.labels.clone()).collect();
        let (labels, table, pick, cluster) =
            consensus_pick(&all, config.k, &facts).expect("a non-empty cluster exists");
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

    let run_id = format!(
        "{}-{}",
        chrono::Utc::now().format("%Y%m%dT%H%M%SZ"),
        &Uuid::new_v4().simple().to_string()[..8]
    );
    let mut report = RunReport {
        run_id: run_id.clone(),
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
        train_seconds: summaries.iter().map(|s| s.train_seconds).sum::<f64>() / runs as f64,
        prepare_seconds,
        selected: Selected {
            cp: patterns[pick].clone(),
            cluster: clusters[cluster].clone(),
            rule,
        },
        clusters,
        per_seed_picks,
        pick_frequencies,
        runs: summaries,
        cps,
        labels: labels.clone(),
        embeddings: trained[0].embeddings.iter().map(|e| e.to_vec()).collect(),
        dir: None,
    };
    if let Some(root) = runs_dir {
        let dir = root.join(&run_id);
        write_run(&dir, &report, &trained, &labels, pick)?;
        report.dir = Some(dir);
    }
    Ok(report)
}

fn write_run(
    dir: &Path,
    report: &RunReport,
    trained: &[Trained],
    labels: &[usize],
    pick: usize,
) -> Result<(), RunError> {
    // Written to a temporary name and renamed, so a run directory is complete or absent.
    let tmp = dir.with_extension("partial");
    std::fs::create_dir_all(tmp.join("weights"))?;
    let json = |v: &dyn erased::Json| v.to_pretty();
    std::fs::write(tmp.join("config.json"), json(&report.config))?;
    std::fs::write(tmp.join("report.json"), json(report))?;
    let mut csv = String::from("seed,epoch,loss,accuracy\n");
    for r in &report.runs {
        for (e, (l, a)) in r.loss.iter().zip(&r.accuracy).enumerate() {
            csv.push_str(&format!("{},{},{l},{a}\n", r.seed, e + 1));
        }
    }
    std::fs::write(tmp.join("curves.csv"), csv)?;
    let first = &report.runs[0];
    let title = format!(
        "RGCN training, seed {}, {} wiring, {} epochs",
        first.seed,
        report.config.wiring.as_str(),
        report.epochs
    );
    let svg = plot::curve_svg(&first.loss, &first.accuracy, &title);
    std::fs::write(tmp.join("loss.svg"), svg)?;
    let points: Vec<Vec<f32>> = trained[0].embeddings.iter().map(|e| e.to_vec()).collect();
    let layout = tsne(&points, trained[0].seed);
    let title = format!(
        "t-SNE of the graph embeddings (seed {}), {} clusters, {} rule",
        trained[0].seed,
        labels.iter().max().map_or(0, |m| m + 1),
        report.selected.rule
    );
    let k = labels.iter().max().map_or(0, |m| m + 1);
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
    let svg = plot::tsne_svg(&layout, labels, &legend, Some((pick, &name)), &title);
    std::fs::write(tmp.join("tsne.svg"), svg)?;
    let device = cpu_device();
    for t in trained {
        RgcnModule::from_params(&t.params, &device)
            .save_file(tmp.join("weights").join(format!("seed-{}.bpk", t.seed)))
            .map_err(|e| RunError::Artifact(format!("{e:?}")))?;
    }
    std::fs::rename(&tmp, dir)?;
    Ok(())
}

mod erased {
    pub trait Json {
        fn to_pretty(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn to_pretty(&self) -> String {
            serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
        }
    }
}
