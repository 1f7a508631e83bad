//! `cpmem train`: a run over the store's active CPs in this process, recorded in the run
//! store like the service's (`trigger: cli`), shown with progress bars, then printed as
//! tables or as the run's JSON document.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use crate::config::Settings;
use crate::domain::{RunOverrides, RunPhase, RunProgress, RunStatus};
use crate::jobs::{ForegroundRun, RgcnTrainer, Trainer};
use crate::ml::graph::Wiring;
use crate::ml::run::{RunReport, cp_kind};
use crate::ml::selection::ClusterSummary;
use crate::store::Store;

/// How often the bars redraw from the run's progress.
const REDRAW: Duration = Duration::from_millis(100);

/// Trains with `overrides` (validated; unset ones from the settings) and prints the result:
/// a table, or with `json` the run's document. Ctrl-C stops the run, recorded `cancelled`.
pub async fn run_train(
    settings: &Settings,
    store: Arc<dyn Store>,
    overrides: RunOverrides,
    wiring: Wiring,
    json: bool,
) -> anyhow::Result<()> {
    let encoder = overrides.encoder.unwrap_or(settings.training.encoder);
    let trainer = Arc::new(RgcnTrainer::new(
        settings.model_dir.clone(),
        settings.data_dir.join("runs"),
    ));
    // Before the lease and the record: a missing model is the user's to fix, not a failed run.
    trainer.check(encoder).map_err(anyhow::Error::msg)?;
    let progress = Arc::new(Mutex::new(RunProgress::default()));
    let cancel = Arc::new(AtomicBool::new(false));
    let on_interrupt = cancel.clone();
    tokio::spawn(async move {
        if tokio::signal::ctrl_c().await.is_ok() {
            eprintln!("stopping the run (Ctrl-C)");
            on_interrupt.store(true, Ordering::SeqCst);
        }
    });
    let bars = tokio::spawn(draw_bars(progress.clone()));
    let foreground = ForegroundRun {
        store,
        trainer,
        settings: &settings.training,
        holder: format!("{}/cli-{}", settings.replica_id, std::process::id()),
        overrides,
        wiring,
        progress,
        cancel,
    };
    let (run, report) = foreground
        .execute(|lease| {
            eprintln!(
                "waiting for {} to finish training (its lease runs until {})",
                lease.holder, lease.until
            )
        })
        .await?;
    bars.abort();
    let _ = bars.await;
    let Some(report) = report.filter(|_| run.status == RunStatus::Succeeded) else {
        anyhow::bail!(
            "training run {} {}: {}",
            run.id,
            run.status.as_str(),
            run.reason.as_deref().unwrap_or("no reason recorded")
        );
    };
    let mut out = std::io::stdout().lock();
    if json {
        // The document as recorded, so it is the API's to the last digit.
        serde_json::to_writer(&mut out, &run.result)?;
        writeln!(out)?;
    } else {
        print_report(&mut out, &report)?;
        let folder = settings.data_dir.join("runs").join(run.id.to_string());
        print_where(&mut out, run.id, &folder)?;
    }
    Ok(())
}

/// A bar per training, redrawn from the run's progress until the task is aborted.
async fn draw_bars(progress: Arc<Mutex<RunProgress>>) {
    let bars = MultiProgress::new();
    let style = ProgressStyle::with_template(
        "{prefix:>18} {bar:30} {pos:>5}/{len} epochs  {msg}  {elapsed}",
    )
    .expect("the progress template is valid");
    let mut current: Option<(u32, ProgressBar)> = None;
    let mut redraw = tokio::time::interval(REDRAW);
    loop {
        redraw.tick().await;
        let p = progress.lock().expect("progress lock").clone();
        if p.phase != RunPhase::Training {
            if p.phase != RunPhase::Embedding
                && let Some((_, bar)) = current.take()
            {
                bar.finish();
            }
            continue;
        }
        if current
            .as_ref()
            .is_none_or(|(training, _)| *training != p.training)
        {
            if let Some((_, bar)) = current.take() {
                bar.finish();
            }
            let bar = bars.add(ProgressBar::new(p.epochs.into()));
            bar.set_style(style.clone());
            bar.set_prefix(format!("training {}/{}", p.training, p.trainings));
            current = Some((p.training, bar));
        }
        if let Some((_, bar)) = &current {
            bar.set_position(p.epoch.into());
            if let (Some(loss), Some(accuracy)) = (p.loss, p.accuracy) {
                bar.set_message(format!("loss {loss:.4} acc {accuracy:.4}"));
            }
        }
    }
}

fn print_where(out: &mut dyn Write, id: uuid::Uuid, folder: &Path) -> std::io::Result<()> {
    writeln!(
        out,
        "run {id} recorded: GET /v1/training-runs/{id}, files in {}",
        folder.display()
    )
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
