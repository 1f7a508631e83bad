//! CPs as the graphs the RGCN learns from (ARCHITECTURE.md, "Learning"), all in one batch.
//!
//! Per CP: a situation node (class 0), a cp node (class 1), and one node per present action
//! (human step k → class 2 + k, k < 3; robot step k → class 5 + k, k < 5). Labelled edges
//! `cp -has_situation-> situation` (relation 0), `situation -has_human_action_k-> action`
//! (1 + k) and `situation -has_robot_action_k-> action` (4 + k); their inverses are relation
//! + 9, and every node has a self-loop (18): 19 relations.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use crate::domain::{Action, PatternContent};
use crate::ml::encoder::{CachedEncoder, EncoderError, SentenceEncoder, node_sentence};

/// Labelled edge types (the paper's ontology, within one CP).
pub const LABELLED_RELATIONS: usize = 9;
/// Labelled, inverse and self-loop relations.
pub const RELATIONS: usize = 2 * LABELLED_RELATIONS + 1;
pub const SELF_LOOP: usize = RELATIONS - 1;
pub const NODE_CLASSES: usize = 10;
/// Human steps the ontology has classes for; the robot has [`crate::domain::MAX_STEPS`].
pub const HUMAN_STEPS: usize = 3;
pub const ROBOT_STEPS: usize = 5;
/// Outcome numbers on the cp node.
pub const CP_FEATURES: usize = 6;

pub const HAS_SITUATION: usize = 0;

/// Relation id of `has_human_action_k`.
pub fn has_human_action(k: usize) -> usize {
    1 + k
}

/// Relation id of `has_robot_action_k`.
pub fn has_robot_action(k: usize) -> usize {
    1 + HUMAN_STEPS + k
}

/// The ontology's name of a labelled relation (`has_situation`, `has_robot_action_1`, ...).
pub fn relation_name(rel: usize) -> String {
    match rel {
        HAS_SITUATION => "has_situation".to_owned(),
        r if r < 1 + HUMAN_STEPS => format!("has_human_action_{}", r - 1),
        r if r < LABELLED_RELATIONS => format!("has_robot_action_{}", r - 1 - HUMAN_STEPS),
        r if r < SELF_LOOP => format!("inverse_{}", relation_name(r - LABELLED_RELATIONS)),
        _ => "self_loop".to_owned(),
    }
}

/// How action edges are wired.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Wiring {
    /// Each `has_*_action_k` edge goes to its own action node.
    #[default]
    Correct,
    /// The published notebook's graph, mistakes included, which is what produced the paper's
    /// loss 0.0948 / accuracy 95.5%:
    /// - edges were wired by vertex label, so every `has_*_action_k` edge of a CP lands on
    ///   its first node of that label (human or robot action), and the other action nodes
    ///   receive no message from the situation;
    /// - "first" is in the order JanusGraph listed the situation's neighbours: by edge-label
    ///   id, i.e. the order the labels were first written (CPs by `cp_num`, human steps before
    ///   robot steps). In the study data `has_robot_action_1` precedes `has_robot_action_0`;
    /// - PyG's `add_self_loops` took the node count from the largest index an edge names, so
    ///   action nodes listed after the last wired node got no self-loop either.
    Notebook,
}

impl Wiring {
    pub fn as_str(self) -> &'static str {
        match self {
            Wiring::Correct => "correct",
            Wiring::Notebook => "notebook",
        }
    }

    pub fn parse(raw: &str) -> Option<Self> {
        match raw {
            "correct" => Some(Wiring::Correct),
            "notebook" => Some(Wiring::Notebook),
            _ => None,
        }
    }
}

/// Turns node sentences into vectors; [`CachedEncoder`] in the service, anything
/// deterministic in tests.
pub trait TextEmbedder {
    fn dim(&self) -> usize;
    /// One vector of length `dim()` per sentence, in order.
    fn embed(&self, sentences: &[&str]) -> Result<Vec<Vec<f32>>, EncoderError>;
}

impl TextEmbedder for CachedEncoder {
    fn dim(&self) -> usize {
        CachedEncoder::dim(self)
    }
    fn embed(&self, sentences: &[&str]) -> Result<Vec<Vec<f32>>, EncoderError> {
        self.encode(sentences)
    }
}

impl TextEmbedder for SentenceEncoder {
    fn dim(&self) -> usize {
        SentenceEncoder::dim(self)
    }
    fn embed(&self, sentences: &[&str]) -> Result<Vec<Vec<f32>>, EncoderError> {
        self.encode(sentences)
    }
}

/// What a node's input features are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NodeInput {
    /// Row of [`GraphBatch::text_features`] (one per distinct sentence).
    Text(usize),
    /// The six normalised outcome numbers.
    Cp([f32; CP_FEATURES]),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// Which CP (graph) of the batch.
    pub graph: usize,
    pub class: usize,
    pub input: NodeInput,
}

/// A directed edge between batch node ids.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Edge {
    pub src: usize,
    pub dst: usize,
    pub rel: usize,
}

/// All CPs' graphs as one disjoint union: nodes of graph g are
/// `offsets[g]..offsets[g + 1]`.
#[derive(Debug, Clone)]
pub struct GraphBatch {
    pub wiring: Wiring,
    pub dim: usize,
    pub nodes: Vec<Node>,
    pub offsets: Vec<usize>,
    /// The labelled edges only (inverses and self-loops are implied, see [`Self::messages`]).
    pub edges: Vec<Edge>,
    /// Distinct node sentences, and their vectors (row-major, `dim` per row).
    pub sentences: Vec<String>,
    pub text_features: Vec<f32>,
    /// Action nodes left out because the ontology has no class for them (a human action after
    /// step 2); zero for the study data.
    pub dropped_actions: usize,
    /// Nodes that get no self-loop message (sorted; only the notebook wiring has any).
    pub without_self_loop: Vec<usize>,
}

/// The class and relation of a human or robot action at step `k`; `None` past the steps the
/// ontology has classes for.
fn action_slot(human: bool, k: usize) -> Option<(usize, usize)> {
    match human {
        true if k < HUMAN_STEPS => Some((2 + k, has_human_action(k))),
        false if k < ROBOT_STEPS => Some((5 + k, has_robot_action(k))),
        _ => None,
    }
}

/// A CP's actions as `(human, step, action)`: human actions first, then robot actions, each
/// by step (the notebook wrote them in this order too).
fn present_actions(p: &PatternContent) -> impl Iterator<Item = (bool, usize, &Action)> {
    [true, false].into_iter().flat_map(move |human| {
        p.steps.iter().enumerate().filter_map(move |(k, step)| {
            let action = if human { &step.human } else { &step.robot };
            action.as_ref().map(|a| (human, k, a))
        })
    })
}

/// Each action relation's rank in the order the notebook first wrote it: CPs by `cp_num`
/// (its write order; CPs without one after, as given), human steps before robot steps.
/// JanusGraph numbered edge labels in that order and lists a vertex's edges by label id.
fn notebook_label_ranks(patterns: &[&PatternContent]) -> [usize; LABELLED_RELATIONS] {
    let mut order: Vec<&PatternContent> = patterns.to_vec();
    order.sort_by_key(|p| p.cp_num.unwrap_or(u32::MAX));
    let mut rank = [usize::MAX; LABELLED_RELATIONS];
    let mut next = 0;
    for p in order {
        for (human, k, _) in present_actions(p) {
            let Some((_, rel)) = action_slot(human, k) else {
                continue;
            };
            if rank[rel] == usize::MAX {
                rank[rel] = next;
                next += 1;
            }
        }
    }
    rank
}

struct NotebookWiring {
    edges: Vec<Edge>,
    without_self_loop: Vec<usize>,
}

/// One CP's action edges as the notebook built them (see [`Wiring::Notebook`]). `actions`
/// holds (node, relation) and is left in the notebook's vertex order.
fn wire_like_the_notebook(
    situation: usize,
    actions: &mut [(usize, usize)],
    label_rank: &[usize; LABELLED_RELATIONS],
) -> NotebookWiring {
    // The notebook's vertex list: situation, cp (has_situation has the smallest label id),
    // then the actions by label id.
    actions.sort_by_key(|&(_, rel)| label_rank[rel]);
    let is_human = |rel: usize| rel < has_robot_action(0);
    let first_human = actions.iter().position(|&(_, rel)| is_human(rel));
    let first_robot = actions.iter().position(|&(_, rel)| !is_human(rel));
    let edges = actions
        .iter()
        .map(|&(_, rel)| {
            let first = if is_human(rel) {
                first_human
            } else {
                first_robot
            };
            Edge {
                src: situation,
                dst: actions[first.expect("an action of this kind exists")].0,
                rel,
            }
        })
        .collect();
    // Positions after the last wired node are beyond PyG's inferred node count.
    let last_wired = first_human.max(first_robot);
    let mut without_self_loop: Vec<usize> = match last_wired {
        Some(last) => actions[last + 1..].iter().map(|&(node, _)| node).collect(),
        None => Vec::new(),
    };
    without_self_loop.sort_unstable();
    NotebookWiring {
        edges,
        without_self_loop,
    }
}

/// The maxima the cp features are divided by (1 where a maximum is 0, so features stay 0).
fn feature_maxima(patterns: &[&PatternContent]) -> [f32; CP_FEATURES] {
    let mut max = [0f32; CP_FEATURES];
    for p in patterns {
        for (m, v) in max.iter_mut().zip(raw_features(p)) {
            *m = m.max(v);
        }
    }
    max.map(|m| if m > 0.0 { m } else { 1.0 })
}

/// ticks_lasted, time_elapsed, remaining_rocks, victim_harm, success, round (0 when absent).
fn raw_features(p: &PatternContent) -> [f32; CP_FEATURES] {
    let o = p.outcome;
    [
        o.map_or(0.0, |o| o.ticks_lasted as f32),
        o.map_or(0.0, |o| o.time_elapsed as f32),
        o.map_or(0.0, |o| o.remaining_rocks as f32),
        o.map_or(0.0, |o| o.victim_harm as f32),
        o.map_or(0.0, |o| f32::from(u8::from(o.success))),
        p.round.map_or(0.0, |r| r as f32),
    ]
}

/// The sentence of an action node.
pub fn action_sentence(a: &Action) -> String {
    node_sentence(
        a.action.as_ref().map(|t| t.as_str()),
        a.actor.as_ref().map(|t| t.as_str()),
        a.location.as_ref().map(|t| t.as_str()),
        a.object.as_ref().map(|t| t.as_str()),
    )
}

/// The sentence of a situation node: the flattened situation (later items win).
pub fn situation_sentence(p: &PatternContent) -> String {
    let s = &p.situation_flat;
    node_sentence(
        None,
        s.actor.as_ref().map(|t| t.as_str()),
        s.location.as_ref().map(|t| t.as_str()),
        s.object.as_ref().map(|t| t.as_str()),
    )
}

impl GraphBatch {
    /// Builds the batch and embeds its distinct sentences once.
    pub fn build(
        patterns: &[&PatternContent],
        embedder: &dyn TextEmbedder,
        wiring: Wiring,
    ) -> Result<Self, EncoderError> {
        let maxima = feature_maxima(patterns);
        let mut sentence_ids: HashMap<String, usize> = HashMap::new();
        let mut sentences: Vec<String> = Vec::new();
        let mut intern = |s: String| -> usize {
            if let Some(&id) = sentence_ids.get(&s) {
                return id;
            }
            sentences.push(s.clone());
            sentence_ids.insert(s, sentences.len() - 1);
            sentences.len() - 1
        };
        let mut nodes = Vec::new();
        let mut offsets = vec![0];
        let mut edges = Vec::new();
        let mut dropped_actions = 0;
        let mut without_self_loop = Vec::new();
        let label_rank = notebook_label_ranks(patterns);
        for (g, p) in patterns.iter().enumerate() {
            let situation = nodes.len();
            nodes.push(Node {
                graph: g,
                class: 0,
                input: NodeInput::Text(intern(situation_sentence(p))),
            });
            let cp = nodes.len();
            let mut feats = raw_features(p);
            for (f, m) in feats.iter_mut().zip(maxima) {
                *f /= m;
            }
            nodes.push(Node {
                graph: g,
                class: 1,
                input: NodeInput::Cp(feats),
            });
            edges.push(Edge {
                src: cp,
                dst: situation,
                rel: HAS_SITUATION,
            });
            // (node, relation) of each action node.
            let mut actions: Vec<(usize, usize)> = Vec::new();
            for (human, k, action) in present_actions(p) {
                let Some((class, rel)) = action_slot(human, k) else {
                    dropped_actions += 1;
                    continue;
                };
                actions.push((nodes.len(), rel));
                nodes.push(Node {
                    graph: g,
                    class,
                    input: NodeInput::Text(intern(action_sentence(action))),
                });
            }
            match wiring {
                Wiring::Correct => edges.extend(actions.iter().map(|&(dst, rel)| Edge {
                    src: situation,
                    dst,
                    rel,
                })),
                Wiring::Notebook => {
                    let wired = wire_like_the_notebook(situation, &mut actions, &label_rank);
                    edges.extend(wired.edges);
                    without_self_loop.extend(wired.without_self_loop);
                }
            }
            offsets.push(nodes.len());
        }
        let dim = embedder.dim();
        let refs: Vec<&str> = sentences.iter().map(String::as_str).collect();
        let vectors = embedder.embed(&refs)?;
        let mut text_features = Vec::with_capacity(sentences.len() * dim);
        for v in &vectors {
            if v.len() != dim {
                return Err(EncoderError::Output(format!(
                    "embedder returned a {}-d vector, expected {dim}",
                    v.len()
                )));
            }
            text_features.extend_from_slice(v);
        }
        Ok(Self {
            wiring,
            dim,
            nodes,
            offsets,
            edges,
            sentences,
            text_features,
            dropped_actions,
            without_self_loop,
        })
    }

    pub fn graphs(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Every message the RGCN passes: labelled edges, their inverses (relation + 9) and a
    /// self-loop per node (relation 18) except [`Self::without_self_loop`].
    pub fn messages(&self) -> Vec<Edge> {
        let mut out = Vec::with_capacity(2 * self.edges.len() + self.nodes.len());
        out.extend_from_slice(&self.edges);
        out.extend(self.edges.iter().map(|e| Edge {
            src: e.dst,
            dst: e.src,
            rel: e.rel + LABELLED_RELATIONS,
        }));
        let mut unlooped = self.without_self_loop.iter().peekable();
        out.extend(
            (0..self.nodes.len())
                .filter(|&i| unlooped.next_if_eq(&&i).is_none())
                .map(|i| Edge {
                    src: i,
                    dst: i,
                    rel: SELF_LOOP,
                }),
        );
        out
    }

    /// Labelled action edges of graph `g`, by relation id.
    pub fn action_edge_counts(&self, g: usize) -> [usize; LABELLED_RELATIONS] {
        let mut counts = [0; LABELLED_RELATIONS];
        let range = self.offsets[g]..self.offsets[g + 1];
        for e in self.edges.iter().filter(|e| range.contains(&e.src)) {
            counts[e.rel] += 1;
        }
        counts[HAS_SITUATION] = 0;
        counts
    }

    pub fn labels(&self) -> Vec<usize> {
        self.nodes.iter().map(|n| n.class).collect()
    }
}
