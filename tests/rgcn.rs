//! The CP graphs, the RGCN (fast pass against burn autodiff), training on the study CPs, and
//! selection.
//!
//! Tests marked "needs the model" use the real encoder (`cpmem model fetch`); without it they
//! say so and pass, except under `CI=true`, where a missing model fails them.

#[path = "support/cps.rs"]
mod cps;

use std::ops::ControlFlow;

use cpmem::domain::{Action, Condition, Outcome, PatternContent, Step, Text};
use cpmem::ml::cpu_device;
use cpmem::ml::graph::{Edge, GraphBatch, NodeInput, Wiring};
use cpmem::ml::rgcn::{
    BatchTensors, FastRgcn, Params, RgcnModule, SpareCores, TrainOptions, parameter_count, train,
    train_on, train_taking_cores,
};
use cps::{HashEmbedder, encoder, study_patterns};

fn text(s: &str) -> Option<Text> {
    Some(Text::parse(s, "t").unwrap())
}

fn action(template: &str, object: &str, location: &str) -> Option<Action> {
    Some(Action {
        action: text(template),
        object: text(object),
        location: text(location),
        actor: None,
    })
}

/// Human acts at steps 0 and 2, the robot at steps 0 and 1.
fn hand_made(round: u32, time_elapsed: u32, success: bool) -> PatternContent {
    let situation = vec![Condition {
        object: text("Large rock"),
        location: text("Top of rock pile"),
        actor: None,
    }];
    PatternContent {
        cp_num: None,
        name: Text::parse("hand made", "name").unwrap(),
        participant: None,
        round: Some(round),
        event_time: None,
        situation_flat: Condition::flatten(&situation),
        situation,
        end_conditions: vec![],
        steps: vec![
            Step {
                human: action("Move to <Object>", "Large rock", "Top of rock pile"),
                robot: action(
                    "Pick up <object> in <location>",
                    "Large rock",
                    "Top of rock pile",
                ),
            },
            Step {
                human: None,
                robot: action(
                    "Drop <object> in <location>",
                    "Large rock",
                    "Left side of field",
                ),
            },
            Step {
                human: action(
                    "Break <object> in <location>",
                    "Small rock",
                    "Top of rock pile",
                ),
                robot: None,
            },
        ],
        outcome: Some(Outcome {
            time_elapsed,
            ticks_lasted: 100,
            remaining_rocks: if success { 0 } else { 4 },
            victim_harm: 200,
            success,
        }),
    }
}

fn e(src: usize, dst: usize, rel: usize) -> Edge {
    Edge { src, dst, rel }
}

#[test]
fn a_hand_made_cp_becomes_the_ontology_graph() {
    let a = hand_made(2, 1500, true);
    let b = hand_made(4, 3000, false);
    let batch = GraphBatch::build(&[&a, &b], &HashEmbedder(16), Wiring::Correct).unwrap();
    // situation, cp, human 0, human 2, robot 0, robot 1, twice.
    assert_eq!(batch.offsets, vec![0, 6, 12]);
    let classes: Vec<usize> = batch.nodes.iter().map(|n| n.class).collect();
    assert_eq!(classes, vec![0, 1, 2, 4, 5, 6, 0, 1, 2, 4, 5, 6]);
    assert_eq!(
        batch.edges[..5],
        [e(1, 0, 0), e(0, 2, 1), e(0, 3, 3), e(0, 4, 4), e(0, 5, 5)]
    );
    assert_eq!(batch.edges[5], e(7, 6, 0), "the second graph is offset");
    let messages = batch.messages();
    assert_eq!(messages.len(), 2 * (2 * 5 + 6));
    assert!(
        messages.contains(&e(2, 0, 10)),
        "inverse of has_human_action_0"
    );
    assert!(
        messages.contains(&e(5, 0, 14)),
        "inverse of has_robot_action_1"
    );
    assert_eq!(messages.iter().filter(|m| m.rel == 18).count(), 12);
    assert!(
        messages
            .iter()
            .filter(|m| m.rel == 18)
            .all(|m| m.src == m.dst)
    );

    // The same sentence is one text row; cp features are divided by their maxima.
    assert_eq!(batch.sentences.len(), 5);
    assert_eq!(batch.nodes[0].input, batch.nodes[6].input);
    let NodeInput::Cp(fa) = batch.nodes[1].input else {
        panic!("node 1 is the cp node")
    };
    let NodeInput::Cp(fb) = batch.nodes[7].input else {
        panic!("node 7 is the cp node")
    };
    // ticks_lasted, time_elapsed, remaining_rocks, victim_harm, success, round
    assert_eq!(fa, [1.0, 0.5, 0.0, 1.0, 1.0, 0.5]);
    assert_eq!(fb, [1.0, 1.0, 1.0, 1.0, 0.0, 1.0]);

    let nb = GraphBatch::build(&[&a, &b], &HashEmbedder(16), Wiring::Notebook).unwrap();
    assert_eq!(
        nb.nodes, batch.nodes,
        "the notebook wiring changes edges only"
    );
    assert_eq!(
        nb.edges[..5],
        [e(1, 0, 0), e(0, 2, 1), e(0, 2, 3), e(0, 4, 4), e(0, 4, 5)],
        "every action edge lands on the first node of its label"
    );
    // Vertex order: situation, cp, human 0, human 2, robot 0, robot 1; robot 0 is the last
    // node an edge names, so robot 1 lies beyond PyG's inferred node count.
    assert_eq!(nb.without_self_loop, vec![5, 11]);
    let nm = nb.messages();
    assert!(
        nm.iter().filter(|m| m.dst == 3).all(|m| m.rel == 18),
        "human step 2 keeps only its self-loop"
    );
    assert!(
        !nm.iter().any(|m| m.dst == 5),
        "robot step 1 receives nothing"
    );
    assert_eq!(nm.len(), 2 * (2 * 5 + 5));
}

/// "First node of that label" is in JanusGraph's order of edge-label ids, i.e. the order the
/// labels were first written: CPs by cp_num, human steps before robot steps.
#[test]
fn the_notebook_wiring_follows_the_order_labels_were_first_written() {
    let mut first = hand_made(1, 1000, true);
    first.cp_num = Some(1);
    first.steps.truncate(2);
    first.steps[1].human = None;
    first.steps[0].robot = None; // human 0, robot 1: has_robot_action_1 is written first
    let mut second = hand_made(1, 1000, true);
    second.cp_num = Some(2);
    second.steps.truncate(2);
    second.steps[0].human = None; // robot 0, robot 1
    // Given in reverse: the write order is cp_num's, not the batch's.
    let nb = GraphBatch::build(&[&second, &first], &HashEmbedder(16), Wiring::Notebook).unwrap();
    let classes: Vec<usize> = nb.nodes.iter().map(|n| n.class).collect();
    assert_eq!(classes, vec![0, 1, 5, 6, 0, 1, 2, 6]);
    assert_eq!(
        nb.edges[..3],
        [e(1, 0, 0), e(0, 3, 5), e(0, 3, 4)],
        "both robot edges land on robot step 1, listed before robot step 0"
    );
    assert_eq!(nb.without_self_loop, vec![2], "robot step 0 comes after it");
    assert_eq!(nb.edges[3..], [e(5, 4, 0), e(4, 6, 1), e(4, 7, 5)]);
}

#[test]
fn parameter_count_matches_the_design_and_burn() {
    assert_eq!(parameter_count(384), 65_130);
    assert_eq!(parameter_count(768), 128_874);
    for dim in [384, 768] {
        let module = RgcnModule::from_params(&Params::init(dim, 0), &cpu_device());
        assert_eq!(
            burn::module::Module::num_params(&module),
            parameter_count(dim)
        );
    }
}

fn max_rel_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-6);
    a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs())) / scale
}

/// The hand-written backward pass gives burn autodiff's gradients, for every parameter, on
/// the study graphs in both wirings (all 19 relations, cp and text inputs, mean aggregation).
/// The study CPs are taken five times over, so that in each of the two shares of the batch
/// layer 2 runs over more than one range of nodes (`L2_RANGE` in `fast/mod.rs`).
#[test]
fn fast_gradients_equal_burn_autodiff() {
    let study = study_patterns();
    let refs: Vec<&PatternContent> = std::iter::repeat_n(&study, 5).flatten().collect();
    for wiring in [Wiring::Correct, Wiring::Notebook] {
        let batch = GraphBatch::build(&refs, &HashEmbedder(24), wiring).unwrap();
        assert!(batch.nodes.len() > 2 * 2048, "{} nodes", batch.nodes.len());
        // Some training first, so ReLUs are mixed and nothing is at its initial symmetry.
        let mut params = Params::init(24, 7);
        let mut net = FastRgcn::new(&batch);
        let mut grads = params.zeros_like();
        let mut adam = cpmem::ml::rgcn::Adam::new(&params, 1e-2);
        for _ in 0..20 {
            net.forward(&params);
            net.backward(&params, &mut grads);
            adam.step(&mut params, &grads);
        }
        let fast_loss = net.forward(&params).loss;
        net.backward(&params, &mut grads);

        let device = cpu_device().autodiff();
        let module = RgcnModule::from_params(&params, &device);
        let tensors = BatchTensors::new(&batch, &device);
        let loss = module.loss(&tensors);
        let burn_loss = loss.clone().into_scalar::<f32>();
        assert!(
            (fast_loss - burn_loss).abs() < 1e-5,
            "{wiring:?}: loss {fast_loss} vs burn {burn_loss}"
        );
        let grads_burn = loss.backward();
        fn g<const D: usize>(
            p: &burn::module::Param<burn::tensor::Tensor<D>>,
            grads: &burn::tensor::Gradients,
        ) -> Vec<f32> {
            p.val()
                .grad(grads)
                .expect("a gradient for every parameter")
                .into_data()
                .try_to_vec::<f32>()
                .unwrap()
        }
        let g1 = |p| g::<1>(p, &grads_burn);
        let g2 = |p| g::<2>(p, &grads_burn);
        let g3 = |p| g::<3>(p, &grads_burn);
        let mut w1 = g3(&module.conv1_weight);
        w1.extend(g2(&module.conv1_root));
        let mut w2 = g3(&module.conv2_weight);
        w2.extend(g2(&module.conv2_root));
        let checks = [
            ("w_up", &grads.w_up, g2(&module.w_up)),
            ("w1", &grads.w1, w1),
            ("b1", &grads.b1, g1(&module.conv1_bias)),
            ("w2", &grads.w2, w2),
            ("b2", &grads.b2, g1(&module.conv2_bias)),
            ("w3", &grads.w3, g2(&module.classifier_weight)),
            ("b3", &grads.b3, g1(&module.classifier_bias)),
        ];
        for (name, fast, burn) in checks {
            let diff = max_rel_diff(fast, &burn);
            assert!(diff < 1e-4, "{wiring:?} {name}: relative difference {diff}");
        }
    }
}

/// Two threads run the same operations on every value as one, so they must give the same
/// bits: losses, weights and embeddings. On the study graphs, on two hand-made ones, on one
/// (so that a share has no nodes), stopped half-way, and gone on alone half-way.
#[test]
fn two_threads_train_to_the_same_bits_as_one() {
    let study = study_patterns();
    let (a, b) = (hand_made(2, 1500, true), hand_made(4, 3000, false));
    let batches = [study.iter().collect::<Vec<_>>(), vec![&a, &b], vec![&a]];
    let options = TrainOptions {
        epochs: 300,
        seed: 3,
        ..TrainOptions::default()
    };
    for (i, refs) in batches.iter().enumerate() {
        let batch = GraphBatch::build(refs, &HashEmbedder(40), Wiring::Correct).unwrap();
        let run = |threads| {
            train_on(&batch, &options, threads, &mut |_, _| {
                ControlFlow::Continue(())
            })
            .expect("not stopped")
        };
        let (one, two) = (run(1), run(2));
        assert_eq!(
            (one.two_threads_from, two.two_threads_from),
            (None, Some(1))
        );
        assert_eq!(one.curve, two.curve, "batch {i}: the losses");
        assert_eq!(one.params, two.params, "batch {i}: the weights");
        assert_eq!(one.embeddings, two.embeddings, "batch {i}: the embeddings");
        assert!(one.last().loss < one.curve[0].loss, "batch {i}: it learns");
        for threads in [1, 2] {
            let mut seen = 0;
            let stopped = train_on(&batch, &options, threads, &mut |epoch, eval| {
                seen = epoch;
                assert_eq!(eval, one.curve[epoch - 1], "batch {i}, {threads} threads");
                if epoch == 150 {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
                }
            });
            assert!(stopped.is_none(), "batch {i}, {threads} threads: stopped");
            assert_eq!(
                seen, 150,
                "batch {i}, {threads} threads: no epoch after the stop"
            );
        }
        // The first thread dawdling in `on_epoch` keeps the second waiting long enough to
        // sleep at most meetings, as a busy machine would: the training goes on alone.
        let dawdled = train_on(&batch, &options, 2, &mut |epoch, _| {
            if (101..=130).contains(&epoch) {
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            ControlFlow::Continue(())
        })
        .expect("not stopped");
        let alone_from = dawdled.alone_from.expect("went on alone");
        assert!(
            alone_from <= 201,
            "batch {i}: alone from epoch {alone_from}"
        );
        assert_eq!(one.curve, dawdled.curve, "batch {i}, alone: the losses");
        assert_eq!(one.params, dawdled.params, "batch {i}, alone: the weights");
        assert_eq!(
            one.embeddings, dawdled.embeddings,
            "batch {i}, alone: the embeddings"
        );
        // A core that comes free mid-training (a run's worker with no training left) is taken
        // at the next epoch.
        let spare = SpareCores::default();
        let grown = train_taking_cores(&batch, &options, &spare, &mut |epoch, _| {
            if epoch == 100 {
                spare.add(1);
            }
            ControlFlow::Continue(())
        })
        .expect("not stopped");
        assert_eq!(grown.two_threads_from, Some(101), "batch {i}");
        assert_eq!(one.curve, grown.curve, "batch {i}, grown: the losses");
        assert_eq!(one.params, grown.params, "batch {i}, grown: the weights");
        assert_eq!(
            one.embeddings, grown.embeddings,
            "batch {i}, grown: the embeddings"
        );
    }
}

#[test]
fn one_gradient_step_decreases_the_loss() {
    let a = hand_made(2, 1500, true);
    let b = hand_made(4, 3000, false);
    let batch = GraphBatch::build(&[&a, &b], &HashEmbedder(32), Wiring::Correct).unwrap();
    let mut params = Params::init(32, 1);
    let mut net = FastRgcn::new(&batch);
    let mut grads = params.zeros_like();
    let before = net.forward(&params).loss;
    net.backward(&params, &mut grads);
    cpmem::ml::rgcn::Adam::new(&params, 1e-3).step(&mut params, &grads);
    let after = net.forward(&params).loss;
    assert!(after < before, "loss {before} → {after}");
}

#[test]
fn the_study_cps_give_the_papers_graph_counts() {
    let study = study_patterns();
    let refs: Vec<&PatternContent> = study.iter().collect();
    for wiring in [Wiring::Correct, Wiring::Notebook] {
        let batch = GraphBatch::build(&refs, &HashEmbedder(8), wiring).unwrap();
        assert_eq!(batch.graphs(), 209);
        assert_eq!(batch.nodes.len(), 964);
        assert_eq!(batch.edges.len(), 755);
        // 222 action nodes follow the last wired node of their CP in the notebook's order.
        let unlooped = if wiring == Wiring::Notebook { 222 } else { 0 };
        assert_eq!(batch.without_self_loop.len(), unlooped);
        assert_eq!(batch.messages().len(), 2_474 - unlooped);
        assert_eq!(batch.sentences.len(), 88, "distinct node sentences");
        assert_eq!(batch.dropped_actions, 0);
        let mut classes = [0usize; 10];
        for n in &batch.nodes {
            classes[n.class] += 1;
        }
        assert_eq!(classes[0], 209);
        assert_eq!(classes[1], 209);
        assert!(
            classes.iter().all(|&c| c > 0),
            "all ten classes occur: {classes:?}"
        );
    }
}

fn study_batch(encoder: &cpmem::ml::encoder::CachedEncoder, wiring: Wiring) -> GraphBatch {
    let study = study_patterns();
    let refs: Vec<&PatternContent> = study.iter().collect();
    GraphBatch::build(&refs, encoder, wiring).unwrap()
}

/// Needs the model. Reference (PyG): accuracy 1.000, loss 0.0000 at epoch 2000 for seeds
/// 0, 1, 2 (correct wiring); 0.9575 and 0.114 / 0.108 / 0.112 (notebook wiring).
#[test]
fn training_on_the_study_cps_reaches_the_reference() {
    let Some(encoder) = encoder() else { return };
    for (wiring, acc, loss) in [
        (Wiring::Correct, 0.999..=1.0, 0.0..=0.01),
        (Wiring::Notebook, 0.94..=0.97, 0.08..=0.13),
    ] {
        let batch = study_batch(&encoder, wiring);
        for seed in 0..3 {
            let options = TrainOptions {
                seed,
                ..TrainOptions::default()
            };
            let trained = train(&batch, &options, &mut |_, _| ControlFlow::Continue(())).unwrap();
            let last = trained.last();
            eprintln!(
                "{wiring:?} seed {seed}: epoch 1 loss {:.4} acc {:.4}; epoch 2000 loss {:.4} acc {:.4} ({:.2} s)",
                trained.curve[0].loss,
                trained.curve[0].accuracy,
                last.loss,
                last.accuracy,
                trained.seconds
            );
            assert!(
                acc.contains(&last.accuracy),
                "{wiring:?} seed {seed}: {last:?}"
            );
            assert!(
                loss.contains(&last.loss),
                "{wiring:?} seed {seed}: {last:?}"
            );
            assert_eq!(trained.embeddings.len(), 209);
        }
    }
}

// ---------------------------------------------------------------------------------------
// Selection

use cpmem::domain::{Pattern, Status};
use cpmem::ml::run::{Progress, RunError, TrainConfig, train_and_select};
use cpmem::ml::run_folder;
use cpmem::ml::selection::{
    CpFacts, cluster_co_association, co_association, consensus_pick, kmeans, paper_pick, summarize,
};
use std::sync::atomic::AtomicBool;

fn fact(success: bool, time: f64) -> CpFacts {
    let mut edges = [0; 9];
    edges[4] = 1; // has_robot_action_0
    if !success {
        edges[1] = 1; // has_human_action_0
    }
    CpFacts {
        success,
        time_elapsed: time,
        remaining_rocks: if success { 0.0 } else { 5.0 },
        victim_harm: 100.0,
        action_edges: edges,
    }
}

/// Two far-apart groups; the successful one is a plus sign around its exact centre.
#[test]
fn kmeans_tables_and_the_papers_rule_on_a_known_set() {
    let points: Vec<Vec<f32>> = vec![
        vec![10.0, 10.0],
        vec![11.0, 10.0],
        vec![9.0, 10.0],
        vec![10.0, 11.0],
        vec![10.0, 9.0],
        vec![-10.0, -10.0],
        vec![-11.0, -10.0],
        vec![-10.0, -12.0],
    ];
    let facts: Vec<CpFacts> = (0..8).map(|i| fact(i < 5, 1000.0 + i as f64)).collect();
    let (labels, centroids) = kmeans(&points, 2, 42);
    assert_eq!(labels, kmeans(&points, 2, 42).0, "seeded");
    assert!(labels[..5].iter().all(|&l| l == labels[0]));
    assert!(labels[5..].iter().all(|&l| l == labels[5]));
    assert_ne!(labels[0], labels[5]);
    let table = summarize(&labels, centroids.len(), &facts);
    let good = &table[labels[0]];
    assert_eq!(good.size, 5);
    assert_eq!(good.success_rate, 1.0);
    assert_eq!(good.mean_time_elapsed, 1002.0);
    assert_eq!(good.mean_remaining_rocks, 0.0);
    let bad = &table[labels[5]];
    assert_eq!(bad.success_rate, 0.0);
    let robot0 = bad
        .edge_labels
        .iter()
        .find(|l| l.label == "has_robot_action_0")
        .unwrap();
    assert_eq!((robot0.count, robot0.percent), (3, 50.0));
    assert_eq!(
        paper_pick(&points, &table, &centroids),
        Some((0, labels[0]))
    );
}

#[test]
fn consensus_clusters_the_co_association_and_takes_the_medoid() {
    let runs = vec![
        vec![0, 0, 0, 1, 1, 1],
        vec![1, 1, 1, 0, 0, 0],
        vec![0, 0, 1, 1, 1, 1],
    ];
    let c = co_association(&runs);
    assert_eq!(c[1], 1.0);
    assert!((c[2] - 2.0 / 3.0).abs() < 1e-12);
    assert!((c[2 * 6 + 3] - 1.0 / 3.0).abs() < 1e-12);
    assert_eq!(cluster_co_association(&c, 6, 2), vec![0, 0, 0, 1, 1, 1]);
    assert_eq!(cluster_co_association(&c, 6, 6), vec![0, 1, 2, 3, 4, 5]);
    let facts: Vec<CpFacts> = (0..6).map(|i| fact(i < 3, 1000.0)).collect();
    let (labels, table, pick, cluster) = consensus_pick(&runs, 2, &facts).unwrap();
    assert_eq!(labels, vec![0, 0, 0, 1, 1, 1]);
    assert_eq!(cluster, 0);
    assert_eq!(table[0].success_rate, 1.0);
    // 0 and 1 tie on mean co-association (5/6) ahead of 2 (2/3): the earlier CP wins.
    assert_eq!(pick, 0);
}

fn as_pattern(content: PatternContent) -> Pattern {
    let now = chrono::Utc::now();
    Pattern {
        id: uuid::Uuid::new_v4(),
        status: Status::Active,
        status_reason: None,
        version: 1,
        created_at: now,
        updated_at: now,
        episode_id: None,
        content,
    }
}

#[test]
fn a_run_is_recorded_and_can_be_cancelled() {
    let patterns: Vec<Pattern> = (0..12)
        .map(|i| as_pattern(hand_made(1 + i % 8, 1000 + 150 * i, i % 3 == 0)))
        .collect();
    let config = TrainConfig {
        epochs: 30,
        trainings: 2,
        k: 3,
        ..TrainConfig::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let mut epochs_seen = 0;
    let outcome = train_and_select(
        &patterns,
        &HashEmbedder(16),
        &config,
        &mut |p| {
            if let Progress::Epoch { .. } = p {
                epochs_seen += 1;
            }
        },
        &AtomicBool::new(false),
    )
    .unwrap();
    let report = &outcome.report;
    assert_eq!(epochs_seen, 60);
    assert_eq!(report.parameters, parameter_count(16));
    assert_eq!(report.seeds.len(), 2);
    assert_eq!(report.seeds[0], 0);
    assert_eq!(report.per_seed_picks.len(), 2);
    assert_eq!(report.selected.rule, "consensus");
    assert!(patterns.iter().any(|p| p.id == report.selected.cp.id));
    assert_eq!(outcome.trainings[0].curve.len(), 30);
    let run_dir = run_folder::write(dir.path(), "run-1", &outcome).unwrap();
    assert_eq!(run_dir, dir.path().join("run-1"));
    for file in [
        "config.json",
        "report.json",
        "curves.csv",
        "clusters.csv",
        "loss.svg",
        "clusters.svg",
    ] {
        let bytes = std::fs::read(run_dir.join(file)).unwrap();
        assert!(!bytes.is_empty(), "{file}");
    }
    let svg = std::fs::read_to_string(run_dir.join("clusters.svg")).unwrap();
    assert_eq!(svg, outcome.plots.clusters);
    assert_eq!(
        svg.matches("<circle").count(),
        12 + 1,
        "every CP and the ring"
    );
    // The folder's report is the run's document, as the API and `cpmem train --json` show it.
    let saved = std::fs::read_to_string(run_dir.join("report.json")).unwrap();
    assert_eq!(saved, serde_json::to_string_pretty(report).unwrap());
    let curves = std::fs::read_to_string(run_dir.join("curves.csv")).unwrap();
    assert_eq!(
        curves.lines().count(),
        1 + 2 * 30,
        "a header and every epoch of both"
    );
    let clusters = std::fs::read_to_string(run_dir.join("clusters.csv")).unwrap();
    assert_eq!(clusters.lines().count(), 1 + 12, "a header and every CP");
    // The saved weights are the trained ones.
    let weights = run_dir.join("weights").join("seed-0.bpk");
    let blank = RgcnModule::from_params(&Params::init(16, 99), &cpu_device());
    let loaded = burn::module::Module::load_file(blank, &weights).to_params();
    let batch = GraphBatch::build(
        &patterns.iter().map(|p| &p.content).collect::<Vec<_>>(),
        &HashEmbedder(16),
        Wiring::Correct,
    )
    .unwrap();
    let retrained = train(
        &batch,
        &TrainOptions {
            epochs: 30,
            ..TrainOptions::default()
        },
        &mut |_, _| ControlFlow::Continue(()),
    )
    .unwrap();
    assert_eq!(
        loaded, retrained.params,
        "training is deterministic and saved exactly"
    );

    let cancel = AtomicBool::new(false);
    let err = train_and_select(
        &patterns,
        &HashEmbedder(16),
        &config,
        &mut |p| {
            if let Progress::Epoch { epoch: 5, .. } = p {
                cancel.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        },
        &cancel,
    )
    .unwrap_err();
    assert!(matches!(err, RunError::Cancelled));
}

fn is_pick_up_first_robot_only(p: &PatternContent) -> bool {
    p.steps.iter().all(|s| s.human.is_none())
        && p.steps
            .first()
            .and_then(|s| s.robot.as_ref())
            .is_some_and(|a| {
                a.action
                    .as_ref()
                    .is_some_and(|t| t.as_str().starts_with("Pick up"))
            })
}

/// Situation Large rock at Top of rock pile; robot Pick up, then robot Drop; no human action.
fn is_papers_kind(p: &PatternContent) -> bool {
    let flat = &p.situation_flat;
    let robot: Vec<&str> = p
        .steps
        .iter()
        .filter_map(|s| s.robot.as_ref()?.action.as_ref().map(|t| t.as_str()))
        .collect();
    is_pick_up_first_robot_only(p)
        && flat
            .object
            .as_ref()
            .is_some_and(|t| t.as_str() == "Large rock")
        && flat
            .location
            .as_ref()
            .is_some_and(|t| t.as_str() == "Top of rock pile")
        && robot.len() == 2
        && robot[1].starts_with("Drop")
}

/// Needs the model. The consensus pick for base seeds 0, 1, 2 (5 runs each).
#[test]
fn the_consensus_pick_on_the_study_cps_is_stable() {
    let Some(encoder) = encoder() else { return };
    let patterns: Vec<Pattern> = study_patterns().into_iter().map(as_pattern).collect();
    let mut papers_kind = 0;
    for seed in 0..3 {
        let config = TrainConfig {
            seed,
            ..TrainConfig::default()
        };
        let report = train_and_select(
            &patterns,
            &encoder,
            &config,
            &mut |_| {},
            &AtomicBool::new(false),
        )
        .unwrap()
        .report;
        let picked = &report.selected.cp.content;
        eprintln!(
            "base seed {seed}: consensus pick cp_num {:?} (cluster size {}, success {:.3}); per seed: {:?}",
            picked.cp_num,
            report.selected.cluster.size,
            report.selected.cluster.success_rate,
            report
                .per_seed_picks
                .iter()
                .map(|p| p.cp.cp_num)
                .collect::<Vec<_>>()
        );
        assert!(
            is_pick_up_first_robot_only(picked),
            "seed {seed}: {picked:?}"
        );
        papers_kind += usize::from(is_papers_kind(picked));
    }
    assert!(papers_kind >= 2, "the paper's kind in {papers_kind} of 3");
}
