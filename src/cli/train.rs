//! What `cpmem train` prints; the real CLI only loads the CPs and calls [`run_train`].

use std::io::Write;
use std::path::Path;
use std::sync::atomic::AtomicBool;

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use crate::domain::Pattern;
use crate::ml::encoder::{CachedEncoder, SentenceEncoder};
use crate::ml::run::{Progress, RunReport, TrainConfig, train_and_select};
use crate::ml::selection::ClusterSummary;

/// Trains on `patterns` with `config.encoder`'s vectors (its model found from `model_dir`),
/// records the run under `<data_dir>/runs/`, and prints the result: a table, or with `json`
/// one JSON object.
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
        Progress::Preparing => {}
        Progress::Epoch {
            run,
            runs,
            seed,
            epoch,
            epochs,
            eval,
        } => {
            let bar = current.get_or_insert_with(|| {
                let b = bars.add(ProgressBar::new(epochs as u64));
                b.set_style(style.clone());
                b.set_prefix(format!("run {}/{runs} seed {seed}", run + 1));
                b
            });
            if epoch % 20 == 0 || epoch == epochs {
                bar.set_position(epoch as u64);
                bar.set_message(format!("loss {:.4} acc {:.4}", eval.loss, eval.accuracy));
            }
        }
        Progress::RunDone { .. } => {
            if let Some(b) = current.take() {
                b.finish();
            }
        }
        Progress::Selecting => {}
    };
    let runs_dir = data_dir.join("runs");
    let report = train_and_select(
        patterns,
        &encoder,
        config,
        Some(&runs_dir),
        &mut progress,
        &AtomicBool::new(false),
    )?;
    let mut out = std::io::stdout().lock();
    if json {
        serde_json::to_writer(&mut out, &json_summary(&report))?;
        writeln!(out)?;
    } else {
        print_report(&mut out, &report)?;
    }
    Ok(())
}

/// The report without per-epoch curves and per-CP lists (those are in the run directory).
pub fn json_summary(report: &RunReport) -> serde_json::Value {
    let mut v = serde_json::to_value(report).unwrap_or_default();
    if let Some(obj) = v.as_object_mut() {
        obj.remove("cps");
        if let Some(runs) = obj.get_mut("runs").and_then(|r| r.as_array_mut()) {
            for r in runs {
                if let Some(r) = r.as_object_mut() {
                    r.remove("loss");
                    r.remove("accuracy");
                    r.remove("labels");
                }
            }
        }
    }
    v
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
    for run in &r.runs {
        writeln!(
            out,
            "seed {:>6}: loss {:.4} accuracy {:.4} in {:.2} s; paper's rule picks cp_num {} (cluster {})",
            run.seed,
            run.final_loss,
            run.final_accuracy,
            run.train_seconds,
            run.pick
                .cp
                .cp_num
                .map_or_else(|| "-".into(), |n| n.to_string()),
            run.pick.cluster
        )?;
    }
    writeln!(out, "\nclusters ({} rule):", r.selected.rule)?;
    print_table(out, &r.clusters)?;
    if r.runs.len() > 1 {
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
        crate::ml::run::cp_kind(&cp.content)
    )?;
    if let Some(dir) = &r.dir {
        writeln!(out, "run recorded in {}", dir.display())?;
    }
    Ok(())
}
