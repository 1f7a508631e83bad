//! `cpmem train`: a run over the store's active CPs, with progress bars, recorded in a run
//! folder, then printed as tables or as the run's JSON document.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::AtomicBool;

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use uuid::Uuid;

use crate::domain::Pattern;
use crate::ml::encoder::{CachedEncoder, SentenceEncoder};
use crate::ml::run::{Progress, RunReport, TrainConfig, cp_kind, train_and_select};
use crate::ml::run_folder;
use crate::ml::selection::ClusterSummary;

/// Trains on `patterns` with `config.encoder`'s vectors (its model found from `model_dir`),
/// records the run in `<data_dir>/runs/<id>/`, and prints the result: a table, or with `json`
/// the run's document.
pub fn run_train(
    patterns: &[Pattern],
    model_dir: &Path,
    data_dir: &Path,
    config: &TrainConfig,
    json: bool,
) -> anyhow::Result<()> {
    let encoder = CachedEncoder::new(SentenceEncoder::load_encoder(model_dir, config.encoder)?);
    let bars = MultiProgress::new();
    let style = ProgressStyle::with_template(
        "{prefix:>18} {bar:30} {pos:>5}/{len} epochs  {msg}  {elapsed}",
    )
    .expect("the progress template is valid");
    let mut current: Option<ProgressBar> = None;
    let mut progress = |p: Progress| match p {
        Progress::Preparing | Progress::Selecting => {}
        Progress::Epoch {
            training,
            trainings,
            seed,
            epoch,
            epochs,
            eval,
        } => {
            let bar = current.get_or_insert_with(|| {
                let b = bars.add(ProgressBar::new(epochs as u64));
                b.set_style(style.clone());
                b.set_prefix(format!("training {}/{trainings} seed {seed}", training + 1));
                b
            });
            if epoch % 20 == 0 || epoch == epochs {
                bar.set_position(epoch as u64);
                bar.set_message(format!("loss {:.4} acc {:.4}", eval.loss, eval.accuracy));
            }
        }
        Progress::TrainingDone { .. } => {
            if let Some(b) = current.take() {
                b.finish();
            }
        }
    };
    let outcome = train_and_select(
        patterns,
        &encoder,
        config,
        &mut progress,
        &AtomicBool::new(false),
    )?;
    let dir = run_folder::write(
        &data_dir.join("runs"),
        &Uuid::new_v4().to_string(),
        &outcome,
    )?;
    let mut out = std::io::stdout().lock();
    if json {
        serde_json::to_writer(&mut out, &outcome.report)?;
        writeln!(out)?;
    } else {
        print_report(&mut out, &outcome.report)?;
        writeln!(out, "run recorded in {}", dir.display())?;
    }
    Ok(())
}

fn print_table(out: &mut dyn Write, clusters: &[ClusterSummary]) -> std::io::Result<()> {
    writeln!(
        out,
        "{:>7} {:>5} {:>8} {:>12} {:>10} {:>10}  action edge labels (count, % of the cluster's)",
        "cluster", "size", "success", "time_elapsed", "rocks_left", "harm"
    )?;
    for c in clusters {
        let labels: Vec<String> = c
            .edge_labels
            .iter()
            .filter(|l| l.count > 0)
            .map(|l| format!("{} {} ({:.1}%)", l.label, l.count, l.percent))
            .collect();
        writeln!(
            out,
            "{:>7} {:>5} {:>8.3} {:>12.1} {:>10.2} {:>10.1}  {}",
            c.cluster,
            c.size,
            c.success_rate,
            c.mean_time_elapsed,
            c.mean_remaining_rocks,
            c.mean_victim_harm,
            labels.join(", ")
        )?;
    }
    Ok(())
}

fn print_report(out: &mut dyn Write, r: &RunReport) -> std::io::Result<()> {
    writeln!(
        out,
        "{} CPs, {} nodes, {} labelled edges ({} messages); {} parameters (D = {}, {}); {} wiring",
        r.graphs,
        r.nodes,
        r.labelled_edges,
        r.messages,
        r.parameters,
        r.dim,
        r.config.encoder.as_str(),
        r.config.wiring.as_str()
    )?;
    for training in &r.trainings {
        writeln!(
            out,
            "seed {:>6}: loss {:.4} accuracy {:.4} in {:.2} s; paper's rule picks cp_num {} (cluster {})",
            training.seed,
            training.final_loss,
            training.final_accuracy,
            training.train_seconds,
            training
                .pick
                .cp
                .cp_num
                .map_or_else(|| "-".into(), |n| n.to_string()),
            training.pick.cluster
        )?;
    }
    writeln!(out, "\nclusters ({} rule):", r.selected.rule)?;
    print_table(out, &r.clusters)?;
    if r.trainings.len() > 1 {
        writeln!(
            out,
            "\nhow often each kind of CP was picked (paper's rule per seed):"
        )?;
        for f in &r.pick_frequencies {
            writeln!(out, "  {}x  {}", f.count, f.kind)?;
        }
    }
    let cp = &r.selected.cp;
    writeln!(
        out,
        "\nselected ({} rule, cluster {}): {} (cp_num {}, id {})\n  {}",
        r.selected.rule,
        r.selected.cluster.cluster,
        cp.content.name,
        cp.content
            .cp_num
            .map_or_else(|| "-".into(), |n| n.to_string()),
        cp.id,
        cp_kind(&cp.content)
    )?;
    Ok(())
}
