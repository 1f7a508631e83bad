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
    BatchTensors, FastRgcn, Params, RgcnModule, TrainOptions, parameter_count, train,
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
    let nm = nb.messages();
    assert!(
        nm.iter().filter(|m| m.dst == 5).all(|m| m.rel == 18),
        "robot step 1 keeps only its self-loop"
    );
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
#[test]
fn fast_gradients_equal_burn_autodiff() {
    let study = study_patterns();
    let refs: Vec<&PatternContent> = study.iter().collect();
    for wiring in [Wiring::Correct, Wiring::Notebook] {
        let batch = GraphBatch::build(&refs, &HashEmbedder(24), wiring).unwrap();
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
        assert_eq!(batch.messages().len(), 2_474);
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
