//! Hand-written forward and backward pass of the RGCN, specialised to this data.
//!
//! Why by hand: the whole batch is ~1,000 nodes × 8 channels, so burn's per-operation
//! dispatch and allocation cost far more than the arithmetic; 2000 epochs with autodiff take
//! seconds, this takes a fraction of one. `tests/rgcn.rs` checks every gradient against burn
//! autodiff on the same parameters ([`super::reference`]).
//!
//! What makes it cheap: layer 1's input never changes except through `W_up`, so
//! - each message's input is either a text row (one of the few distinct sentences) or a cp
//!   node's `f · W_up`; for text the product `t_s · W_r` is computed once per distinct
//!   (sentence, relation) pair, for cp nodes `f · (W_up · W_r)` with a 6×8 matrix;
//! - the per-relation means are folded into fixed coefficients per (node, pair);
//! - each slab's text pairs are one block, so layer 1's weight gradient is a matrix
//!   product per slab rather than a rank-1 update per pair;
//! - numbers too small to move a weight are flushed before they turn subnormal (slow);
//! - the long products are bound by loads: the forward pass takes four sentences per load of
//!   a weight row, the weight gradient eight input channels per load of a gradient row;
//! - layer 2 runs a weight slab at a time, its 8×8 matrix held in registers (in runs of
//!   destination nodes, for the cache), and layer 1's gradient is gathered by pair, so no
//!   add waits on another's store;
//! - the passes run with AVX2 and FMA where the CPU has them;
//! - all buffers are allocated once.
//!
//! The batch is cut into two [`Share`]s, so that one training can run on two cores
//! (`two_threads.rs`). A share owns some weight slabs (their products, their gradient, their
//! Adam step) and a run of whole graphs (their nodes' rows). An epoch is three phases: the
//! pair products; the nodes, forward and back; the slabs' gradients and Adam. Only the phase
//! boundaries pass data between shares. One thread runs the same phases one share after the
//! other, so a training gives the same bits on one thread or two.

// Index loops over fixed-size rows read like the algebra and are what LLVM vectorises.
#![allow(clippy::needless_range_loop)]

mod adam;
mod kernels;
mod two_threads;

use std::ops::Range;
use std::sync::{RwLock, RwLockReadGuard, RwLockWriteGuard};

pub use adam::Adam;
use kernels::{Kernels, Pass, ROWS, axpy, on_widest_simd, outer_add, short_row_times};
pub use two_threads::Ended;

use crate::ml::fastmath::exp_nonpositive;
use crate::ml::graph::{CP_FEATURES, GraphBatch, NODE_CLASSES, NodeInput};

use super::params::{HIDDEN, Params, ROOT, SLABS};

const H: usize = HIDDEN;
const C: usize = NODE_CLASSES;
/// The classes padded to whole 8-lane registers.
const C_PADDED: usize = 16;
/// The share that owns `W_up` and every slab cp nodes send through, so that `W_up`'s
/// gradient and step need no other share.
const CP_SHARE: usize = 1;

/// One input product of layer 1: a distinct sentence or a cp node, times one weight slab.
#[derive(Debug, Clone, Copy)]
enum Source {
    Text(usize),
    Cp(usize),
}

#[derive(Debug, Clone, Copy)]
struct Pair {
    source: Source,
    slab: usize,
}

/// Layer 2's message, between two nodes of one share (rows of that share).
#[derive(Debug, Clone, Copy)]
struct Message {
    src: usize,
    dst: usize,
    coef: f32,
}

/// A row of one share's array (a pair product, or a node), and the coefficient it is summed
/// with.
#[derive(Debug, Clone, Copy)]
struct Link {
    share: u32,
    row: u32,
    coef: f32,
}

impl Link {
    #[inline(always)]
    fn of<'a>(&self, rows: &[&'a [f32]; 2]) -> &'a [f32] {
        let row = self.row as usize;
        &rows[self.share as usize][row * H..(row + 1) * H]
    }
}

/// Layer 2's messages into one range of [`L2_RANGE`] nodes through one weight slab: a slab at
/// a time, so its 8×8 matrix stays in registers, and a range at a time, so that on large
/// batches the node rows it reads and writes (32 bytes a node each) stay in cache.
struct L2Run {
    slab: usize,
    messages: Range<usize>,
}

/// Nodes per [`L2Run`]: their rows are 64 KB an array, and a pass touches two or three arrays,
/// well within a core's L2 (512 KB on the Zen 3 machines these figures come from).
const L2_RANGE: usize = 2048;

/// One slab's text pairs: a contiguous run of pair ids, and the sentence of each, so that
/// `dW_slab = Tᵀ · dP` is one matrix product per slab instead of one rank-1 update of the
/// whole slab per pair.
struct TextBlock {
    slab: usize,
    pairs: Range<usize>,
    sentences: Vec<usize>,
}

impl TextBlock {
    /// `pairs` must list text pairs first, grouped by slab.
    fn group(pairs: &[Pair]) -> Vec<Self> {
        let mut blocks: Vec<Self> = Vec::new();
        for (p, pair) in pairs.iter().enumerate() {
            let Source::Text(sentence) = pair.source else {
                break;
            };
            match blocks.last_mut() {
                Some(block) if block.slab == pair.slab => {
                    block.pairs.end = p + 1;
                    block.sentences.push(sentence);
                }
                _ => blocks.push(Self {
                    slab: pair.slab,
                    pairs: p..p + 1,
                    sentences: vec![sentence],
                }),
            }
        }
        blocks
    }
}

/// What every share reads and none writes.
struct Inputs {
    dim: usize,
    /// Nodes in the batch (the loss is a mean over all of them).
    n: usize,
    text: Vec<f32>,
    cp_feats: Vec<[f32; CP_FEATURES]>,
}

/// A share's sums over its nodes: the forward pass's loss and hits, and the gradients of the
/// arrays every node adds to.
struct NodeSums {
    loss: f64,
    correct: usize,
    b1: [f32; H],
    w2: Vec<f32>, // [slabs][8][8]
    b2: [f32; H],
    w3: [[f32; C_PADDED]; H],
    b3: [f32; C_PADDED],
}

/// What a share's phases leave for the other share: its pair products, its nodes' gradients
/// after the ReLU, its sums. Only its own share writes them, between the barriers that order
/// the phases; the locks make a wrong order wait, never race.
struct Handoff {
    p: RwLock<Vec<f32>>,   // [the share's pairs][8]
    da1: RwLock<Vec<f32>>, // [the share's nodes][8]
    sums: RwLock<NodeSums>,
}

/// The rows only their share reads.
struct Buffers {
    m_cp: Vec<f32>, // [cp_slabs][6][8]: W_up · W_r
    h1: Vec<f32>,   // [n][8] pre-activation
    a1: Vec<f32>,   // [n][8]
    h2: Vec<f32>,   // [n][8]
    z: Vec<f32>,    // [n][10] softmax, then dL/dz
    dh2: Vec<f32>,
    dp: Vec<f32>,
    dm_cp: Vec<f32>,
}

/// Some weight slabs and a run of whole graphs: the slabs' pair products, gradient and Adam
/// step, and the graphs' node rows (a graph's messages stay inside it, so layer 2 stays
/// inside its share).
struct Share {
    slabs: Vec<usize>,
    /// Text pairs first, by slab, then cp pairs.
    pairs: Vec<Pair>,
    text_blocks: Vec<TextBlock>,
    /// Slabs that cp sources use, and each cp pair's index into them.
    cp_slabs: Vec<usize>,
    cp_slab_of_pair: Vec<usize>,
    /// Whether `W_up`'s gradient and step are this share's ([`CP_SHARE`]).
    owns_w_up: bool,
    /// The nodes (of either share) each pair's product goes to, in node order.
    users_start: Vec<usize>,
    users: Vec<Link>,
    /// This share's nodes (of the batch), and their labels.
    nodes: Range<usize>,
    labels: Vec<usize>,
    /// Layer 1, CSR by node: the pairs (of either share) each node sums.
    l1_start: Vec<usize>,
    l1: Vec<Link>,
    /// Layer 2's messages, in runs.
    l2_runs: Vec<L2Run>,
    l2: Vec<Message>,
    buf: Buffers,
}

/// The batch in the layout the passes need, and their buffers.
pub struct FastRgcn {
    inputs: Inputs,
    shares: [Share; 2],
    handoff: [Handoff; 2],
}

/// Loss and accuracy of one forward pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eval {
    pub loss: f32,
    pub accuracy: f32,
}

fn read<T>(lock: &RwLock<T>) -> RwLockReadGuard<'_, T> {
    lock.read().expect("a training thread panicked")
}

fn write<T>(lock: &RwLock<T>) -> RwLockWriteGuard<'_, T> {
    lock.write().expect("a training thread panicked")
}

/// Which share does each weight slab: [`CP_SHARE`] those cp nodes send through, the rest
/// longest first to the share with less work so far. A slab's work is counted in text pairs
/// (its text products, forward and gradient), rated from the one-thread phase times: its
/// Adam step as ~8, and for a cp slab its pass through `W_up` as ~24 and each cp product as
/// 1/20.
fn share_out_slabs<'a>(pairs: impl IntoIterator<Item = &'a Pair>) -> [usize; SLABS] {
    let mut text = [0usize; SLABS];
    let mut cp = [0usize; SLABS];
    for pair in pairs {
        match pair.source {
            Source::Text(_) => text[pair.slab] += 1,
            Source::Cp(_) => cp[pair.slab] += 1,
        }
    }
    let work = |slab: usize| {
        let cp_work = if cp[slab] > 0 { 24 + cp[slab] / 20 } else { 0 };
        text[slab] + 8 + cp_work
    };
    let mut owner = [0; SLABS];
    let mut load = [0; 2];
    for slab in (0..SLABS).filter(|&s| cp[s] > 0) {
        owner[slab] = CP_SHARE;
        load[CP_SHARE] += work(slab);
    }
    let mut rest: Vec<usize> = (0..SLABS).filter(|&s| cp[s] == 0).collect();
    rest.sort_by_key(|&s| std::cmp::Reverse(work(s)));
    for slab in rest {
        let lighter = usize::from(load[1] < load[0]);
        owner[slab] = lighter;
        load[lighter] += work(slab);
    }
    owner
}

impl FastRgcn {
    pub fn new(batch: &GraphBatch) -> Self {
        let n = batch.nodes.len();
        let dim = batch.dim;
        let mut cp_index = vec![usize::MAX; n];
        let mut cp_feats = Vec::new();
        for (i, node) in batch.nodes.iter().enumerate() {
            if let NodeInput::Cp(f) = node.input {
                cp_index[i] = cp_feats.len();
                cp_feats.push(f);
            }
        }
        // Every message plus the root term (slab 19, coefficient 1); mean per relation means
        // each relation's messages into a node share 1 / count.
        let mut msgs: Vec<(usize, usize, usize)> = batch
            .messages()
            .into_iter()
            .map(|e| (e.src, e.dst, e.rel))
            .collect();
        msgs.extend((0..n).map(|i| (i, i, ROOT)));
        let mut indeg = vec![0u32; n * SLABS];
        for &(_, dst, slab) in &msgs {
            indeg[dst * SLABS + slab] += 1;
        }
        let coef = |dst: usize, slab: usize| 1.0 / indeg[dst * SLABS + slab] as f32;

        // Pairs in (text before cp, slab, source) order within each share: each slab's text
        // pairs are then one contiguous block, which the backward pass multiplies as one
        // matrix.
        let source_of = |src: usize| match batch.nodes[src].input {
            NodeInput::Text(s) => Source::Text(s),
            NodeInput::Cp(_) => Source::Cp(cp_index[src]),
        };
        let order_key = |source: Source, slab: usize| match source {
            Source::Text(s) => (0u8, slab, s),
            Source::Cp(c) => (1u8, slab, c),
        };
        let distinct: std::collections::BTreeMap<_, Pair> = msgs
            .iter()
            .map(|&(src, _, slab)| {
                let source = source_of(src);
                (order_key(source, slab), Pair { source, slab })
            })
            .collect();
        let owner = share_out_slabs(distinct.values());
        let mut pairs: [Vec<Pair>; 2] = Default::default();
        let mut pair_at = std::collections::HashMap::with_capacity(distinct.len());
        for (key, pair) in distinct {
            let share = owner[pair.slab];
            pair_at.insert(key, (share, pairs[share].len()));
            pairs[share].push(pair);
        }
        // The graphs cut where the nodes are nearest to halves.
        let cut = batch
            .offsets
            .iter()
            .copied()
            .min_by_key(|&o| o.abs_diff(n / 2))
            .unwrap_or(0);
        let nodes = [0..cut, cut..n];
        let share_of_node = |i: usize| usize::from(i >= cut);
        let node_link = |i: usize, coef: f32| {
            let share = share_of_node(i);
            Link {
                share: share as u32,
                row: (i - nodes[share].start) as u32,
                coef,
            }
        };

        let mut l1_rows: Vec<Vec<Link>> = vec![Vec::new(); n];
        let mut l2_keyed: [Vec<_>; 2] = Default::default();
        for &(src, dst, slab) in &msgs {
            let (share, row) = pair_at[&order_key(source_of(src), slab)];
            let c = coef(dst, slab);
            match l1_rows[dst]
                .iter_mut()
                .find(|l| (l.share as usize, l.row as usize) == (share, row))
            {
                Some(l) => l.coef += c,
                None => l1_rows[dst].push(Link {
                    share: share as u32,
                    row: row as u32,
                    coef: c,
                }),
            }
            let (from, to) = (node_link(src, c), node_link(dst, c));
            assert_eq!(from.share, to.share, "a message between two graphs");
            let message = Message {
                src: from.row as usize,
                dst: to.row as usize,
                coef: c,
            };
            l2_keyed[to.share as usize].push(((message.dst / L2_RANGE, slab), message));
        }
        let mut users_rows: [Vec<Vec<Link>>; 2] =
            std::array::from_fn(|s| vec![Vec::new(); pairs[s].len()]);
        for (dst, row) in l1_rows.iter().enumerate() {
            for l in row {
                users_rows[l.share as usize][l.row as usize].push(node_link(dst, l.coef));
            }
        }
        let labels = batch.labels();
        let mut l1_rows = l1_rows.into_iter();
        // In share order, so that each takes its own nodes' rows of layer 1.
        let shares: [Share; 2] = std::array::from_fn(|share| {
            let range = nodes[share].clone();
            let l1: Vec<Vec<Link>> = l1_rows.by_ref().take(range.len()).collect();
            Share::new(
                share,
                (0..SLABS).filter(|&s| owner[s] == share).collect(),
                std::mem::take(&mut pairs[share]),
                std::mem::take(&mut users_rows[share]),
                range.clone(),
                labels[range].to_vec(),
                l1,
                std::mem::take(&mut l2_keyed[share]),
            )
        });
        let handoff = std::array::from_fn(|s| Handoff {
            p: RwLock::new(vec![0.0; shares[s].pairs.len() * H]),
            da1: RwLock::new(vec![0.0; shares[s].nodes.len() * H]),
            sums: RwLock::new(NodeSums::zero()),
        });
        Self {
            inputs: Inputs {
                dim,
                n,
                text: batch.text_features.clone(),
                cp_feats,
            },
            shares,
            handoff,
        }
    }

    pub fn nodes(&self) -> usize {
        self.inputs.n
    }

    /// Distinct (input, weight slab) products layer 1 computes per pass.
    pub fn input_products(&self) -> usize {
        self.shares.iter().map(|s| s.pairs.len()).sum()
    }

    /// The second layer's node outputs of the last forward pass, `[n][8]`.
    pub fn layer2(&self) -> Vec<f32> {
        self.shares
            .iter()
            .flat_map(|s| &s.buf.h2)
            .copied()
            .collect()
    }

    /// Forward pass: loss (mean cross-entropy over all nodes) and accuracy.
    pub fn forward(&mut self, params: &Params) -> Eval {
        assert_eq!(
            params.dim, self.inputs.dim,
            "parameters for another encoder width"
        );
        let Self {
            inputs,
            shares,
            handoff,
        } = self;
        for (share, h) in shares.iter_mut().zip(handoff.iter()) {
            share.run(PairForward {
                inputs,
                params,
                p: &mut write(&h.p),
            });
        }
        let p = [read(&handoff[0].p), read(&handoff[1].p)];
        for (share, h) in shares.iter_mut().zip(handoff.iter()) {
            share.run(NodeForward {
                params,
                p: [&p[0], &p[1]],
                sums: &mut write(&h.sums),
            });
        }
        evaluate(inputs.n, &[read(&handoff[0].sums), read(&handoff[1].sums)])
    }

    /// Backward pass after [`Self::forward`] with the same `params`: writes dLoss/dθ into
    /// `grads` (overwriting it).
    pub fn backward(&mut self, params: &Params, grads: &mut Params) {
        let Self {
            inputs,
            shares,
            handoff,
        } = self;
        for (share, h) in shares.iter_mut().zip(handoff.iter()) {
            let inv_n = 1.0 / inputs.n as f32;
            share.run(NodeBackward {
                params,
                inv_n,
                da1: &mut write(&h.da1),
                sums: &mut write(&h.sums),
            });
        }
        let da1 = [read(&handoff[0].da1), read(&handoff[1].da1)];
        for share in shares.iter_mut() {
            share.run(PairBackward {
                inputs,
                params,
                da1: [&da1[0], &da1[1]],
                grads,
            });
        }
        add_node_sums(&[read(&handoff[0].sums), read(&handoff[1].sums)], grads);
    }
}

/// The batch's loss and accuracy from both shares' sums.
fn evaluate(n: usize, sums: &[impl std::ops::Deref<Target = NodeSums>; 2]) -> Eval {
    let (loss, correct) = (
        sums[0].loss + sums[1].loss,
        sums[0].correct + sums[1].correct,
    );
    Eval {
        loss: (loss / n as f64) as f32,
        accuracy: correct as f32 / n as f32,
    }
}

/// The gradients every node adds to: both shares' sums, first share first.
fn add_node_sums(sums: &[impl std::ops::Deref<Target = NodeSums>; 2], grads: &mut Params) {
    let (a, b) = (&*sums[0], &*sums[1]);
    for (g, (x, y)) in grads.b1.iter_mut().zip(a.b1.iter().zip(&b.b1)) {
        *g = x + y;
    }
    for (g, (x, y)) in grads.w2.iter_mut().zip(a.w2.iter().zip(&b.w2)) {
        *g = x + y;
    }
    for (g, (x, y)) in grads.b2.iter_mut().zip(a.b2.iter().zip(&b.b2)) {
        *g = x + y;
    }
    for (k, g) in grads.w3.chunks_exact_mut(C).enumerate() {
        for (c, g) in g.iter_mut().enumerate() {
            *g = a.w3[k][c] + b.w3[k][c];
        }
    }
    for (c, g) in grads.b3.iter_mut().enumerate() {
        *g = a.b3[c] + b.b3[c];
    }
}

impl NodeSums {
    fn zero() -> Self {
        Self {
            loss: 0.0,
            correct: 0,
            b1: [0.0; H],
            w2: vec![0.0; SLABS * H * H],
            b2: [0.0; H],
            w3: [[0.0; C_PADDED]; H],
            b3: [0.0; C_PADDED],
        }
    }
}

impl Share {
    #[allow(clippy::too_many_arguments)]
    fn new(
        share: usize,
        slabs: Vec<usize>,
        pairs: Vec<Pair>,
        users_rows: Vec<Vec<Link>>,
        nodes: Range<usize>,
        labels: Vec<usize>,
        l1_rows: Vec<Vec<Link>>,
        mut l2_keyed: Vec<((usize, usize), Message)>,
    ) -> Self {
        let text_blocks = TextBlock::group(&pairs);
        l2_keyed.sort_by_key(|&(key, _)| key);
        let mut l2_runs = Vec::new();
        let mut start = 0;
        for run in l2_keyed.chunk_by(|a, b| a.0 == b.0) {
            let (_, slab) = run[0].0;
            l2_runs.push(L2Run {
                slab,
                messages: start..start + run.len(),
            });
            start += run.len();
        }
        let l2 = l2_keyed.into_iter().map(|(_, m)| m).collect();
        let mut cp_slabs: Vec<usize> = pairs
            .iter()
            .filter(|p| matches!(p.source, Source::Cp(_)))
            .map(|p| p.slab)
            .collect();
        cp_slabs.sort_unstable();
        cp_slabs.dedup();
        let cp_slab_of_pair = pairs
            .iter()
            .map(|p| cp_slabs.binary_search(&p.slab).unwrap_or(usize::MAX))
            .collect();
        let (l1_start, l1) = csr(l1_rows);
        let (users_start, users) = csr(users_rows);
        let (n, npairs, ncs) = (nodes.len(), pairs.len(), cp_slabs.len());
        Self {
            slabs,
            pairs,
            text_blocks,
            cp_slabs,
            cp_slab_of_pair,
            owns_w_up: share == CP_SHARE,
            users_start,
            users,
            nodes,
            labels,
            l1_start,
            l1,
            l2_runs,
            l2,
            buf: Buffers {
                m_cp: vec![0.0; ncs * CP_FEATURES * H],
                h1: vec![0.0; n * H],
                a1: vec![0.0; n * H],
                h2: vec![0.0; n * H],
                z: vec![0.0; n * C],
                dh2: vec![0.0; n * H],
                dp: vec![0.0; npairs * H],
                dm_cp: vec![0.0; ncs * CP_FEATURES * H],
            },
        }
    }

    /// Runs `phase` with the CPU's kernels, compiled as a function of its own: with all the
    /// phases inlined into one loop, the text blocks' gradient ran far slower on two threads
    /// (README, "One training on two cores").
    fn run<P: Phase>(&mut self, phase: P) {
        on_widest_simd(InPhase(self, phase));
    }
}

/// One phase of one share: its arguments, and in `run` its body.
trait Phase {
    fn run<K: Kernels>(self, share: &mut Share, kernels: K);
}

struct InPhase<'a, P>(&'a mut Share, P);

impl<P: Phase> Pass for InPhase<'_, P> {
    type Output = ();
    #[inline(always)]
    fn run<K: Kernels>(self, kernels: K) {
        self.1.run(self.0, kernels);
    }
}

/// Phase 1: this share's pair products, into `p`.
struct PairForward<'a> {
    inputs: &'a Inputs,
    params: &'a Params,
    p: &'a mut [f32],
}

impl Phase for PairForward<'_> {
    #[inline(always)]
    fn run<K: Kernels>(self, share: &mut Share, kernels: K) {
        let Self { inputs, params, p } = self;
        let d = inputs.dim;
        let b = &mut share.buf;
        // W_up · W_r for the slabs cp nodes send through.
        const { assert!(CP_FEATURES >= ROWS) };
        let up = |f: usize| &params.w_up[f * d..(f + 1) * d];
        for (k, &slab) in share.cp_slabs.iter().enumerate() {
            let w = &params.w1[slab * d * H..(slab + 1) * d * H];
            let m = &mut b.m_cp[k * CP_FEATURES * H..(k + 1) * CP_FEATURES * H];
            let first = kernels.rows_times(std::array::from_fn(up), w);
            m[..ROWS * H].copy_from_slice(first.as_flattened());
            for f in ROWS..CP_FEATURES {
                m[f * H..(f + 1) * H].copy_from_slice(&kernels.row_times(up(f), w));
            }
        }
        // Text pairs a block at a time: four sentences share each row of the slab they
        // go through, so a row is loaded once for four products.
        for block in &share.text_blocks {
            let w = &params.w1[block.slab * d * H..(block.slab + 1) * d * H];
            let sentence = |q: usize| match share.pairs[q].source {
                Source::Text(s) => &inputs.text[s * d..(s + 1) * d],
                Source::Cp(_) => unreachable!("text blocks hold text pairs only"),
            };
            let mut q = block.pairs.start;
            while q + ROWS <= block.pairs.end {
                let out = kernels.rows_times(std::array::from_fn(|r| sentence(q + r)), w);
                p[q * H..(q + ROWS) * H].copy_from_slice(out.as_flattened());
                q += ROWS;
            }
            for q in q..block.pairs.end {
                p[q * H..(q + 1) * H].copy_from_slice(&kernels.row_times(sentence(q), w));
            }
        }
        for (q, pair) in share.pairs.iter().enumerate() {
            if let Source::Cp(c) = pair.source {
                let k = share.cp_slab_of_pair[q];
                let out = short_row_times(
                    kernels,
                    &inputs.cp_feats[c],
                    &b.m_cp[k * CP_FEATURES * H..(k + 1) * CP_FEATURES * H],
                );
                p[q * H..(q + 1) * H].copy_from_slice(&out);
            }
        }
    }
}

/// Phase 2, forward: this share's nodes through both layers and the classifier, from both
/// shares' pair products; the loss and hits into `sums`.
struct NodeForward<'a> {
    params: &'a Params,
    p: [&'a [f32]; 2],
    sums: &'a mut NodeSums,
}

impl Phase for NodeForward<'_> {
    #[inline(always)]
    fn run<K: Kernels>(self, share: &mut Share, kernels: K) {
        let Self { params, p, sums } = self;
        let n = share.nodes.len();
        let b = &mut share.buf;
        for i in 0..n {
            let mut acc: [f32; H] = params.b1[..H].try_into().expect("b1 has 8 entries");
            for link in &share.l1[share.l1_start[i]..share.l1_start[i + 1]] {
                axpy(kernels, &mut acc, link.coef, link.of(&p));
            }
            b.h1[i * H..(i + 1) * H].copy_from_slice(&acc);
            for (a, h) in b.a1[i * H..(i + 1) * H].iter_mut().zip(acc) {
                *a = h.max(0.0);
            }
        }
        // Layer 2 a run at a time. Each node gets at most one message a slab in the study
        // graphs, so the adds into it are independent.
        for h in b.h2.chunks_exact_mut(H) {
            h.copy_from_slice(&params.b2[..H]);
        }
        for run in &share.l2_runs {
            let w: [f32; H * H] = params.w2[run.slab * H * H..(run.slab + 1) * H * H]
                .try_into()
                .expect("8×8 slabs");
            for m in &share.l2[run.messages.clone()] {
                let y = short_row_times(kernels, &b.a1[m.src * H..(m.src + 1) * H], &w);
                axpy(kernels, &mut b.h2[m.dst * H..(m.dst + 1) * H], m.coef, &y);
            }
        }
        // Cross-entropy = ln Σ exp(z − max) − (z_label − max), in three passes so that the
        // exponentials are one loop over every node's logits (libm's expf, one at a time,
        // was 5–8% of an epoch). The softmax is kept for the backward pass. The logits are
        // computed padded to two registers.
        let mut w3 = [[0f32; C_PADDED]; H];
        for (row, w) in w3.iter_mut().zip(params.w3.chunks_exact(C)) {
            row[..C].copy_from_slice(w);
        }
        // The padding lanes start at −∞ (their weights are zero), so the max of all lanes is
        // the max of the classes.
        let mut b3 = [f32::NEG_INFINITY; C_PADDED];
        b3[..C].copy_from_slice(&params.b3[..C]);
        let mut loss = 0f64;
        let mut correct = 0usize;
        for i in 0..n {
            let x = &b.h2[i * H..(i + 1) * H];
            let mut z = b3;
            for (&xk, w) in x.iter().zip(&w3) {
                for (zc, &w) in z.iter_mut().zip(w) {
                    *zc = kernels.mul_add(xk, w, *zc);
                }
            }
            // The max as a tree over the lanes, then the first class at it: what a fold
            // keeping the first strictly greater gives. The fold, ten dependent steps a node,
            // made this loop 22 µs an epoch on the study CPs; with the tree it takes 14.
            let max = lane_max(&z);
            let arg = z[..C].iter().position(|&v| v == max).unwrap_or(0);
            let label = share.labels[i];
            loss -= f64::from(z[label] - max);
            if arg == label {
                correct += 1;
            }
            for (shifted, v) in b.z[i * C..(i + 1) * C].iter_mut().zip(z) {
                *shifted = v - max;
            }
        }
        for v in b.z.iter_mut() {
            *v = exp_nonpositive(*v);
        }
        // Σ ln(sum) as the ln of their product, in f64 and a few hundred nodes at a time (each
        // sum is 1 to 10): libm's ln is a call per value, and this loop would otherwise
        // vectorise only around it.
        let mut sums_product = 1f64;
        for (i, z) in b.z.chunks_exact_mut(C).enumerate() {
            let sum: f32 = z.iter().sum();
            sums_product *= f64::from(sum);
            if i % 256 == 255 {
                loss += sums_product.ln();
                sums_product = 1.0;
            }
            for e in z {
                *e = below_to_zero(*e / sum, NEGLIGIBLE_PROBABILITY);
            }
        }
        loss += sums_product.ln();
        sums.loss = loss;
        sums.correct = correct;
    }
}

/// Phase 2, backward, after [`NodeForward`]: this share's nodes back to layer 1's output
/// (`da1`, after the ReLU), and the gradients of the arrays every node adds to into `sums`.
/// `inv_n` is one over the batch's nodes.
struct NodeBackward<'a> {
    params: &'a Params,
    inv_n: f32,
    da1: &'a mut [f32],
    sums: &'a mut NodeSums,
}

impl Phase for NodeBackward<'_> {
    #[inline(always)]
    fn run<K: Kernels>(self, share: &mut Share, kernels: K) {
        let Self {
            params,
            inv_n,
            da1,
            sums,
        } = self;
        let n = share.nodes.len();
        let b = &mut share.buf;
        // Softmax cross-entropy: dz = (softmax − onehot) / n, from the forward's softmax.
        for i in 0..n {
            let z = &mut b.z[i * C..(i + 1) * C];
            for v in z.iter_mut() {
                *v *= inv_n;
            }
            z[share.labels[i]] -= inv_n;
        }
        // Classifier (with Wᵀ so the products are row operations).
        let mut w3t = [[0f32; H]; C];
        for k in 0..H {
            for c in 0..C {
                w3t[c][k] = params.w3[k * C + c];
            }
        }
        // The classifier's gradients sum in local rows padded to two registers: summed in
        // memory, every node's update waited on the last one's store.
        let mut gw3 = [[0f32; C_PADDED]; H];
        let mut gb3 = [0f32; C_PADDED];
        for i in 0..n {
            let mut dz = [0f32; C_PADDED];
            dz[..C].copy_from_slice(&b.z[i * C..(i + 1) * C]);
            let x = &b.h2[i * H..(i + 1) * H];
            for (g, v) in gb3.iter_mut().zip(dz) {
                *g += v;
            }
            for (row, &xk) in gw3.iter_mut().zip(x) {
                for (g, v) in row.iter_mut().zip(dz) {
                    *g = kernels.mul_add(xk, v, *g);
                }
            }
            let mut dh = [0f32; H];
            for c in 0..C {
                for k in 0..H {
                    dh[k] = kernels.mul_add(dz[c], w3t[c][k], dh[k]);
                }
            }
            b.dh2[i * H..(i + 1) * H].copy_from_slice(&dh);
        }
        sums.w3 = gw3;
        sums.b3 = gb3;
        // Layer 2.
        let mut w2t = [[0f32; H * H]; SLABS];
        for (slab, t) in w2t.iter_mut().enumerate() {
            let w = &params.w2[slab * H * H..(slab + 1) * H * H];
            for k in 0..H {
                for j in 0..H {
                    t[j * H + k] = w[k * H + j];
                }
            }
        }
        let mut gb2 = [0f32; H];
        for dh in b.dh2.chunks_exact(H) {
            for (g, v) in gb2.iter_mut().zip(dh) {
                *g += v;
            }
        }
        sums.b2 = gb2;
        // A run at a time, as in the forward pass: the slab's gradient sums in registers, and
        // its transposed weights stay in them.
        sums.w2.fill(0.0);
        da1.fill(0.0);
        for run in &share.l2_runs {
            let (slab, wt) = (run.slab, &w2t[run.slab]);
            let messages = &share.l2[run.messages.clone()];
            // Computed in both loops below rather than kept: a multiply per message, where
            // keeping it would be a store and a load.
            let scaled_dh = |m: &Message| -> [f32; H] {
                let dh: &[f32; H] = b.dh2[m.dst * H..(m.dst + 1) * H]
                    .try_into()
                    .expect("8 channels");
                dh.map(|v| m.coef * v)
            };
            // dW_r = Σ coef · a1[src]ᵀ dh[dst].
            let mut gw = [[0f32; H]; H];
            for m in messages {
                let dh = scaled_dh(m);
                let x = &b.a1[m.src * H..(m.src + 1) * H];
                for (row, &xk) in gw.iter_mut().zip(x) {
                    for (g, v) in row.iter_mut().zip(dh) {
                        *g = kernels.mul_add(xk, v, *g);
                    }
                }
            }
            for (g, v) in sums.w2[slab * H * H..(slab + 1) * H * H]
                .iter_mut()
                .zip(gw.as_flattened())
            {
                *g += v;
            }
            // da1[src] += coef · dh[dst] · W_rᵀ, a row times Wᵀ (the forward's kernel).
            for m in messages {
                let da = short_row_times(kernels, &scaled_dh(m), wt);
                for (a, v) in da1[m.src * H..(m.src + 1) * H].iter_mut().zip(da) {
                    *a += v;
                }
            }
        }
        // ReLU: da1 becomes dL/dh1.
        for (d, &h) in da1.iter_mut().zip(&b.h1) {
            *d = if h > 0.0 { *d } else { 0.0 };
        }
        let mut gb1 = [0f32; H];
        for dh in da1.chunks_exact(H) {
            for (g, v) in gb1.iter_mut().zip(dh) {
                *g += v;
            }
        }
        sums.b1 = gb1;
    }
}

/// Phase 3: layer 1's gradient into this share's pair products, from both shares' nodes, and
/// from them the gradient of this share's slabs (and of `W_up`, for [`CP_SHARE`]), written
/// into `grads`.
struct PairBackward<'a> {
    inputs: &'a Inputs,
    params: &'a Params,
    da1: [&'a [f32]; 2],
    grads: &'a mut Params,
}

impl Phase for PairBackward<'_> {
    #[inline(always)]
    fn run<K: Kernels>(self, share: &mut Share, kernels: K) {
        let Self {
            inputs,
            params,
            da1,
            grads,
        } = self;
        let d = inputs.dim;
        let b = &mut share.buf;
        // Gathered by pair, so that no add waits on the last one's store.
        for (q, dp) in b.dp.chunks_exact_mut(H).enumerate() {
            let mut acc = [0f32; H];
            for link in &share.users[share.users_start[q]..share.users_start[q + 1]] {
                axpy(kernels, &mut acc, link.coef, link.of(&da1));
            }
            dp.copy_from_slice(&acc);
        }
        // dW_slab = Tᵀ · dP, written over the last epoch's gradient (a slab's text pairs are one
        // block, being sorted by slab); slabs without text start from zero.
        for block in &share.text_blocks {
            kernels.outer_products(
                &mut grads.w1[block.slab * d * H..(block.slab + 1) * d * H],
                &inputs.text,
                &block.sentences,
                &b.dp[block.pairs.start * H..block.pairs.end * H],
            );
        }
        for &slab in &share.slabs {
            if !share.text_blocks.iter().any(|block| block.slab == slab) {
                grads.w1[slab * d * H..(slab + 1) * d * H].fill(0.0);
            }
        }
        if !share.owns_w_up {
            return;
        }
        b.dm_cp.fill(0.0);
        for (q, pair) in share.pairs.iter().enumerate() {
            if let Source::Cp(c) = pair.source {
                let g: [f32; H] = b.dp[q * H..(q + 1) * H].try_into().expect("8 channels");
                let k = share.cp_slab_of_pair[q];
                outer_add(
                    kernels,
                    &mut b.dm_cp[k * CP_FEATURES * H..(k + 1) * CP_FEATURES * H],
                    &inputs.cp_feats[c],
                    &g,
                );
            }
        }
        // Through M_r = W_up · W_r: dW_r += W_upᵀ dM_r and dW_up += dM_r W_rᵀ, one row i of
        // the slabs at a time. Row i of each dW_r gains W_upᵀ[i] · dM_r (an 8-lane row
        // product); column i of dW_up gains Σ_r dM_r · W_r[i], summed lane by lane over the
        // slabs in registers and across the lanes once per feature, and written straight into
        // place: no transposed copies of W_up and dW_up, and dW_up's entries stored once.
        let dm = &b.dm_cp;
        for i in 0..d {
            let up: [f32; CP_FEATURES] = std::array::from_fn(|f| params.w_up[f * d + i]);
            let mut dup = [[0f32; H]; CP_FEATURES];
            for (k, &slab) in share.cp_slabs.iter().enumerate() {
                let dm: &[f32; CP_FEATURES * H] = dm[k * CP_FEATURES * H..][..CP_FEATURES * H]
                    .try_into()
                    .expect("6 rows of 8");
                let row = (slab * d + i) * H;
                let w: &[f32; H] = params.w1[row..row + H].try_into().expect("rows of 8");
                let gw: &mut [f32; H] =
                    (&mut grads.w1[row..row + H]).try_into().expect("rows of 8");
                for (g, v) in gw.iter_mut().zip(short_row_times(kernels, &up, dm)) {
                    *g += v;
                }
                for (f, lanes) in dup.iter_mut().enumerate() {
                    for j in 0..H {
                        lanes[j] = kernels.mul_add(w[j], dm[f * H + j], lanes[j]);
                    }
                }
            }
            for (f, lanes) in dup.iter().enumerate() {
                grads.w_up[f * d + i] = lanes.iter().sum();
            }
        }
    }
}

/// The max of 16 lanes as a tree of lane-wise maxima (the same value as a fold: max is
/// exact). A comparison rather than `f32::max`, whose NaN rule LLVM compiled to a compare
/// and a blend besides each max: with it, the tree was no faster than the fold.
#[inline(always)]
fn lane_max(z: &[f32; C_PADDED]) -> f32 {
    let mut lanes = *z;
    let mut width = C_PADDED / 2;
    while width > 0 {
        for j in 0..width {
            let (a, b) = (lanes[j], lanes[j + width]);
            lanes[j] = if a > b { a } else { b };
        }
        width /= 2;
    }
    lanes[0]
}

fn csr<T>(rows: Vec<Vec<T>>) -> (Vec<usize>, Vec<T>) {
    let mut start = Vec::with_capacity(rows.len() + 1);
    let mut flat = Vec::new();
    start.push(0);
    for row in rows {
        flat.extend(row);
        start.push(flat.len());
    }
    (start, flat)
}

/// Subnormal floats (below 1.2e-38) cost x86 cores a microcode assist per operation, about
/// 100×. Late in training the softmax of well-classified nodes, the gradients they send
/// back and Adam's decaying moments head into that range, which made an epoch 60% slower.
/// So values too small to matter become zero before they get there. "Too small": through
/// Adam's ε = 1e-8 a gradient component g moves its weight by at most lr·g/ε per step, so
/// anything under these bounds changes no weight by more than lr·1e-10.
const NEGLIGIBLE_PROBABILITY: f32 = 1e-20;
const NEGLIGIBLE_GRADIENT: f32 = 1e-18;

#[inline(always)]
fn below_to_zero(x: f32, bound: f32) -> f32 {
    if x.abs() < bound { 0.0 } else { x }
}
