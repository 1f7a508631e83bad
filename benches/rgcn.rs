//! RGCN training time against the PyTorch Geometric reference
//! (`../shared/fixtures/reference-training.json`), and how an epoch scales with the data.
//!
//! `cargo bench --bench rgcn` (a release build; the model must have been fetched).
//! `RGCN_BENCH_SEEDS=0,1,2` picks the seeds, `RGCN_BENCH_SCALES=10,100` the synthetic sizes.

#[path = "../tests/support/cps.rs"]
#[allow(dead_code)] // shared with tests/rgcn.rs; the bench needs only some of it
mod cps;

use std::ops::ControlFlow;
use std::time::Instant;

use cpmem::domain::{Action, Condition, Outcome, PatternContent, Step, Text};
use cpmem::ml::graph::{GraphBatch, Wiring};
use cpmem::ml::rgcn::{FastRgcn, Params, TrainOptions, train_on};

const REFERENCE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/fixtures/reference-training.json"
);

fn env_list(name: &str, default: &[u64]) -> Vec<u64> {
    std::env::var(name).ok().map_or_else(
        || default.to_vec(),
        |v| v.split(',').filter_map(|s| s.trim().parse().ok()).collect(),
    )
}

/// (wiring, seed) → (seconds, loss, accuracy at 2000) of the reference runs at D = 384.
fn reference_runs() -> Vec<(String, u64, f64, f64, f64)> {
    let Ok(text) = std::fs::read_to_string(REFERENCE) else {
        return Vec::new();
    };
    let doc: serde_json::Value = serde_json::from_str(&text).expect("fixture parses");
    doc["runs"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|r| r["D"] == 384 && r["up_projection_bias"] == false)
        .map(|r| {
            (
                r["wiring"].as_str().unwrap_or("").to_owned(),
                r["seed"].as_u64().unwrap_or(0),
                r["train_seconds_2000_epochs"].as_f64().unwrap_or(f64::NAN),
                r["loss_at"]["2000"].as_f64().unwrap_or(f64::NAN),
                r["accuracy_at"]["2000"].as_f64().unwrap_or(f64::NAN),
            )
        })
        .collect()
}

/// CPU time of this thread (from the scheduler's statistics, in ns): on a machine shared with
/// other work it says what the run costs, where wall time says what it waited.
fn thread_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns / 1e9)
}

fn t(s: &str) -> Option<Text> {
    Some(Text::parse(s, "t").expect("vocabulary strings are valid"))
}

/// `count` CPs drawn from the study's vocabulary: situations and actions recombined from the
/// study CPs' own strings (templates, objects, locations), outcomes drawn from the study's.
fn synthetic(study: &[PatternContent], count: usize, seed: u64) -> Vec<PatternContent> {
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut next = move |n: usize| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % n as u64) as usize
    };
    let mut templates = Vec::new();
    let mut objects = Vec::new();
    let mut locations = Vec::new();
    for p in study {
        for step in &p.steps {
            for a in [&step.human, &step.robot].into_iter().flatten() {
                templates.extend(a.action.iter().map(|x| x.as_str().to_owned()));
                objects.extend(a.object.iter().map(|x| x.as_str().to_owned()));
                locations.extend(a.location.iter().map(|x| x.as_str().to_owned()));
            }
        }
    }
    for v in [&mut templates, &mut objects, &mut locations] {
        v.sort();
        v.dedup();
    }
    (0..count)
        .map(|_| {
            let base = &study[next(study.len())];
            let situation = vec![Condition {
                object: t(&objects[next(objects.len())]),
                location: t(&locations[next(locations.len())]),
                actor: None,
            }];
            let steps = (0..2 + next(3))
                .map(|k| {
                    let human = k < 3 && next(3) == 0;
                    let robot = next(4) != 0;
                    let mut action = || Action {
                        action: t(&templates[next(templates.len())]),
                        object: t(&objects[next(objects.len())]),
                        location: t(&locations[next(locations.len())]),
                        actor: None,
                    };
                    Step {
                        human: human.then(&mut action),
                        robot: robot.then(&mut action),
                    }
                })
                .collect();
            let outcome: Option<Outcome> = study[next(study.len())].outcome;
            PatternContent {
                situation_flat: Condition::flatten(&situation),
                situation,
                steps,
                outcome,
                ..base.clone()
            }
        })
        .collect()
}

fn main() {
    let Some(encoder) = cps::encoder() else {
        eprintln!("no model: run `cpmem model fetch` first");
        return;
    };
    let study = cps::study_patterns();
    let refs: Vec<&PatternContent> = study.iter().collect();
    let reference = reference_runs();
    let seeds = env_list("RGCN_BENCH_SEEDS", &[0, 1, 2]);

    for threads in [1, 2] {
        println!("2000 epochs on the 209 study CPs (D = 384), {threads} thread(s):");
        for wiring in [Wiring::Correct, Wiring::Notebook] {
            let batch = GraphBatch::build(&refs, &encoder, wiring).expect("study batch");
            for &seed in &seeds {
                let options = TrainOptions {
                    seed,
                    ..TrainOptions::default()
                };
                let cpu = thread_cpu_seconds();
                let trained = train_on(&batch, &options, threads, &mut |_, _| {
                    ControlFlow::Continue(())
                })
                .expect("not cancelled");
                let cpu = thread_cpu_seconds() - cpu;
                let at = |e: usize| trained.curve[e - 1];
                let alone = trained
                    .alone_from
                    .map_or_else(String::new, |e| format!(" (alone from epoch {e})"));
                let reference_line = reference
                    .iter()
                    .find(|r| r.0 == wiring.as_str() && r.1 == seed)
                    .map_or_else(String::new, |r| {
                        format!(
                            " | PyG {:.1} s (loss {:.4} acc {:.4}) → {:.0}x faster",
                            r.2,
                            r.3,
                            r.4,
                            r.2 / trained.seconds
                        )
                    });
                println!(
                    "  {:<8} seed {seed}: {:.3} s wall{alone}, {cpu:.3} s CPU (this thread)  loss@1/100/500/1000/2000 {:.4} {:.4} {:.4} {:.4} {:.4}  acc@2000 {:.4}{reference_line}",
                    wiring.as_str(),
                    trained.seconds,
                    at(1).loss,
                    at(100).loss,
                    at(500).loss,
                    at(1000).loss,
                    at(2000).loss,
                    at(2000).accuracy,
                );
            }
        }
    }

    println!(
        "time per epoch (forward + backward + Adam, one thread, then a training on two) on synthetic CPs from the study vocabulary:"
    );
    let mut scales = vec![1];
    scales.extend(env_list("RGCN_BENCH_SCALES", &[10, 100]));
    for scale in scales {
        let data = if scale == 1 {
            study.clone()
        } else {
            synthetic(&study, study.len() * scale as usize, scale)
        };
        let refs: Vec<&PatternContent> = data.iter().collect();
        let t_build = Instant::now();
        let batch = GraphBatch::build(&refs, &encoder, Wiring::Correct).expect("batch");
        let build = t_build.elapsed().as_secs_f64();
        let mut net = FastRgcn::new(&batch);
        let mut params = Params::init(batch.dim, 0);
        let mut grads = params.zeros_like();
        let mut adam = cpmem::ml::rgcn::Adam::new(&params, 1e-3);
        let epochs = (2000 / scale as usize).max(20);
        // Wall time of each phase, summed over the epochs: where an epoch goes.
        let mut phases = [0f64; 3];
        let mut timed = |phase: usize, f: &mut dyn FnMut()| {
            let t = Instant::now();
            f();
            phases[phase] += t.elapsed().as_secs_f64();
        };
        let start = Instant::now();
        let cpu = thread_cpu_seconds();
        for _ in 0..epochs {
            timed(0, &mut || {
                net.forward(&params);
            });
            timed(1, &mut || net.backward(&params, &mut grads));
            timed(2, &mut || adam.step(&mut params, &grads));
        }
        let per_epoch = start.elapsed().as_secs_f64() / epochs as f64;
        let cpu_per_epoch = (thread_cpu_seconds() - cpu) / epochs as f64;
        let [forward, backward, step] = phases.map(|s| s / epochs as f64 * 1e3);
        let options = TrainOptions {
            epochs,
            ..TrainOptions::default()
        };
        let two = train_on(&batch, &options, 2, &mut |_, _| ControlFlow::Continue(()))
            .expect("not cancelled");
        println!(
            "  {scale:>4}x: {:>6} CPs {:>7} nodes {:>5} distinct sentences {:>6} layer-1 products: {:>8.3} ms/epoch wall (forward {forward:.3}, backward {backward:.3}, Adam {step:.3}), {:>8.3} ms CPU; {:.3} ms/epoch on two threads ({epochs} epochs; graph build + encoding {build:.2} s)",
            batch.graphs(),
            batch.nodes.len(),
            batch.sentences.len(),
            net.input_products(),
            per_epoch * 1e3,
            cpu_per_epoch * 1e3,
            two.seconds / epochs as f64 * 1e3,
        );
    }
}
