//! CPs as the graphs the RGCN learns from (DESIGN.md "Learning"), all in one batch.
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
    /// The published notebook's mistake: edges were wired by vertex label, so every
    /// `has_*_action_k` edge of a CP lands on its first node of that label (human or robot
    /// action) and the other action nodes keep only their self-loop. This reproduces the
    /// paper's loss 0.0948 / accuracy 95.5%.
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
            // Human actions first, then robot actions, each by step: the node order the
            // notebook's "first node with this label" refers to.
            for human in [true, false] {
                let mut first: Option<usize> = None;
                for (k, step) in p.steps.iter().enumerate() {
                    let action = if human { &step.human } else { &step.robot };
                    let Some(action) = action else { continue };
                    let limit = if human { HUMAN_STEPS } else { ROBOT_STEPS };
                    if k >= limit {
                        dropped_actions += 1;
                        continue;
                    }
                    let (class, rel) = if human {
                        (2 + k, has_human_action(k))
                    } else {
                        (5 + k, has_robot_action(k))
                    };
                    let id = nodes.len();
                    nodes.push(Node {
                        graph: g,
                        class,
                        input: NodeInput::Text(intern(action_sentence(action))),
                    });
                    let dst = match wiring {
                        Wiring::Correct => id,
                        Wiring::Notebook => *first.get_or_insert(id),
                    };
                    edges.push(Edge {
                        src: situation,
                        dst,
                        rel,
                    });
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
        })
    }

    pub fn graphs(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Every message the RGCN passes: labelled edges, their inverses (relation + 9) and a
    /// self-loop per node (relation 18).
    pub fn messages(&self) -> Vec<Edge> {
        let mut out = Vec::with_capacity(2 * self.edges.len() + self.nodes.len());
        out.extend_from_slice(&self.edges);
        out.extend(self.edges.iter().map(|e| Edge {
            src: e.dst,
            dst: e.src,
            rel: e.rel + LABELLED_RELATIONS,
        }));
        out.extend((0..self.nodes.len()).map(|i| Edge {
            src: i,
            dst: i,
            rel: SELF_LOOP,
        }));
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
