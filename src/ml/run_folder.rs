//! A run's folder on disk, `<runs_dir>/<name>/`, written once a run has succeeded:
//!
//! - `config.json`, the recipe it ran with;
//! - `report.json`, the run's document (the API's `result`, `cpmem train --json`);
//! - `curves.csv`, every training's loss and accuracy per epoch;
//! - `clusters.csv`, every CP's cluster under the selecting rule and under each training;
//! - `loss.svg` and `clusters.svg`, the plots the API serves;
//! - `weights/seed-<s>.bpk`, each training's RGCN (burn's `save_file`).
//!
//! Written under a temporary name and renamed, so a folder is complete or absent.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use burn::module::Module;

use crate::ml::cpu_device;
use crate::ml::rgcn::RgcnModule;
use crate::ml::run::RunOutcome;

/// Writes `outcome` to `<runs_dir>/<name>/` and returns that path.
pub fn write(runs_dir: &Path, name: &str, outcome: &RunOutcome) -> std::io::Result<PathBuf> {
    let dir = runs_dir.join(name);
    let tmp = dir.with_extension("partial");
    std::fs::create_dir_all(tmp.join("weights"))?;
    let report = &outcome.report;
    std::fs::write(tmp.join("config.json"), pretty(&report.config)?)?;
    std::fs::write(tmp.join("report.json"), pretty(report)?)?;
    std::fs::write(tmp.join("curves.csv"), curves_csv(outcome))?;
    std::fs::write(tmp.join("clusters.csv"), clusters_csv(outcome))?;
    std::fs::write(tmp.join("loss.svg"), &outcome.plots.loss)?;
    std::fs::write(tmp.join("clusters.svg"), &outcome.plots.clusters)?;
    let device = cpu_device();
    for t in &outcome.trainings {
        RgcnModule::from_params(&t.params, &device)
            .save_file(tmp.join("weights").join(format!("seed-{}.bpk", t.seed)))
            .map_err(|e| {
                std::io::Error::other(format!("saving the weights of seed {}: {e:?}", t.seed))
            })?;
    }
    std::fs::rename(&tmp, &dir)?;
    Ok(dir)
}

fn pretty(value: &impl serde::Serialize) -> std::io::Result<String> {
    serde_json::to_string_pretty(value).map_err(std::io::Error::other)
}

fn curves_csv(outcome: &RunOutcome) -> String {
    let mut csv = String::from("seed,epoch,loss,accuracy\n");
    for t in &outcome.trainings {
        for (e, eval) in t.curve.iter().enumerate() {
            let _ = writeln!(csv, "{},{},{},{}", t.seed, e + 1, eval.loss, eval.accuracy);
        }
    }
    csv
}

fn clusters_csv(outcome: &RunOutcome) -> String {
    let mut csv = String::from("cp_id,cp_num,cluster");
    for t in &outcome.trainings {
        let _ = write!(csv, ",seed_{}", t.seed);
    }
    csv.push('\n');
    for (i, cp) in outcome.report.cps.iter().enumerate() {
        let cp_num = cp.cp_num.map(|n| n.to_string()).unwrap_or_default();
        let _ = write!(csv, "{},{cp_num},{}", cp.id, outcome.labels[i]);
        for labels in &outcome.training_labels {
            let _ = write!(csv, ",{}", labels[i]);
        }
        csv.push('\n');
    }
    csv
}
