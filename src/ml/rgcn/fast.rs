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

// Index loops over fixed-size rows read like the algebra and are what LLVM vectorises.
#![allow(clippy::needless_range_loop)]

use crate::ml::fastmath::exp_nonpositive;
use crate::ml::graph::{CP_FEATURES, GraphBatch, NODE_CLASSES, NodeInput};

use super::params::{HIDDEN, Params, ROOT, SLABS};

const H: usize = HIDDEN;
const C: usize = NODE_CLASSES;
/// The classes padded to whole 8-lane registers.
const C_PADDED: usize = 16;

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

#[derive(Debug, Clone, Copy)]
struct Message {
    src: usize,
    dst: usize,
    coef: f32,
}

/// Layer 2's messages into one range of [`L2_RANGE`] nodes through one weight slab: a slab at
/// a time, so its 8×8 matrix stays in registers, and a range at a time, so that on large
/// batches the node rows it reads and writes (32 bytes a node each) stay in cache.
struct L2Run {
    slab: usize,
    messages: std::ops::Range<usize>,
}

/// Nodes per [`L2Run`]: their rows are 64 KB an array, and a pass touches two or three arrays,
/// well within a core's L2 (512 KB on the Zen 3 machines these figures come from).
const L2_RANGE: usize = 2048;

/// One slab's text pairs: a contiguous run of pair ids, and the sentence of each, so that
/// `dW_slab = Tᵀ · dP` is one matrix product per slab instead of one rank-1 update of the
/// whole slab per pair.
struct TextBlock {
    slab: usize,
    pairs: std::ops::Range<usize>,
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

/// Forward state, kept for the backward pass.
struct Buffers {
    m_cp: Vec<f32>, // [cp_slabs][6][8]: W_up · W_r
    p: Vec<f32>,    // [pairs][8]
    h1: Vec<f32>,   // [n][8] pre-activation
    a1: Vec<f32>,   // [n][8]
    h2: Vec<f32>,   // [n][8]
    z: Vec<f32>,    // [n][10] softmax, then dL/dz
    dh2: Vec<f32>,
    da1: Vec<f32>,
    dp: Vec<f32>,
    dm_cp: Vec<f32>,
    up_t: Vec<f32>,  // [dim][6]: W_upᵀ
    dup_t: Vec<f32>, // [dim][8]: dW_upᵀ, the features padded to a register
}

/// The batch in the layout the passes need, and their buffers.
pub struct FastRgcn {
    dim: usize,
    n: usize,
    text: Vec<f32>,
    cp_feats: Vec<[f32; CP_FEATURES]>,
    labels: Vec<usize>,
    pairs: Vec<Pair>,
    text_blocks: Vec<TextBlock>,
    /// Layer 1, CSR by destination: `(pair, coef)`.
    l1_start: Vec<usize>,
    l1: Vec<(usize, f32)>,
    /// The same, CSR by pair: `(destination, coef)` in destination order.
    users_start: Vec<usize>,
    users: Vec<(usize, f32)>,
    /// Slabs that cp sources use, and each cp pair's index into them.
    cp_slabs: Vec<usize>,
    cp_slab_of_pair: Vec<usize>,
    /// Layer 2's messages, in runs.
    l2_runs: Vec<L2Run>,
    l2: Vec<Message>,
    buf: Buffers,
}

/// Loss and accuracy of one forward pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eval {
    pub loss: f32,
    pub accuracy: f32,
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

        // Pair ids in (text before cp, slab, source) order: each slab's text pairs are then
        // one contiguous block, which the backward pass multiplies as one matrix.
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
        let pair_ids: std::collections::HashMap<_, usize> =
            distinct.keys().enumerate().map(|(i, k)| (*k, i)).collect();
        let pairs: Vec<Pair> = distinct.into_values().collect();
        let text_blocks = TextBlock::group(&pairs);
        let mut l1_rows: Vec<Vec<(usize, f32)>> = vec![Vec::new(); n];
        let mut l2_keyed = Vec::with_capacity(msgs.len());
        for &(src, dst, slab) in &msgs {
            let p = pair_ids[&order_key(source_of(src), slab)];
            let c = coef(dst, slab);
            match l1_rows[dst].iter_mut().find(|(q, _)| *q == p) {
                Some((_, w)) => *w += c,
                None => l1_rows[dst].push((p, c)),
            }
            l2_keyed.push(((dst / L2_RANGE, slab), Message { src, dst, coef: c }));
        }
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
        let mut users_rows: Vec<Vec<(usize, f32)>> = vec![Vec::new(); pairs.len()];
        for (dst, row) in l1_rows.iter().enumerate() {
            for &(p, c) in row {
                users_rows[p].push((dst, c));
            }
        }
        let (l1_start, l1) = csr(l1_rows);
        let (users_start, users) = csr(users_rows);
        let npairs = pairs.len();
        let ncs = cp_slabs.len();
        Self {
            dim,
            n,
            text: batch.text_features.clone(),
            cp_feats,
            labels: batch.labels(),
            pairs,
            text_blocks,
            l1_start,
            l1,
            users_start,
            users,
            cp_slabs,
            cp_slab_of_pair,
            l2_runs,
            l2,
            buf: Buffers {
                m_cp: vec![0.0; ncs * CP_FEATURES * H],
                p: vec![0.0; npairs * H],
                h1: vec![0.0; n * H],
                a1: vec![0.0; n * H],
                h2: vec![0.0; n * H],
                z: vec![0.0; n * C],
                dh2: vec![0.0; n * H],
                da1: vec![0.0; n * H],
                dp: vec![0.0; npairs * H],
                dm_cp: vec![0.0; ncs * CP_FEATURES * H],
                up_t: vec![0.0; dim * CP_FEATURES],
                dup_t: vec![0.0; dim * H],
            },
        }
    }

    pub fn nodes(&self) -> usize {
        self.n
    }

    /// Distinct (input, weight slab) products layer 1 computes per pass.
    pub fn input_products(&self) -> usize {
        self.pairs.len()
    }

    /// The second layer's node outputs of the last forward pass, `[n][8]`.
    pub fn layer2(&self) -> &[f32] {
        &self.buf.h2
    }

    /// Forward pass: loss (mean cross-entropy over all nodes) and accuracy.
    pub fn forward(&mut self, params: &Params) -> Eval {
        on_widest_simd(ForwardPass { net: self, params })
    }

    #[inline(always)]
    fn forward_with<K: Kernels>(&mut self, params: &Params, kernels: K) -> Eval {
        assert_eq!(params.dim, self.dim, "parameters for another encoder width");
        let d = self.dim;
        let b = &mut self.buf;
        // W_up · W_r for the slabs cp nodes send through.
        const { assert!(CP_FEATURES >= ROWS) };
        let up = |f: usize| &params.w_up[f * d..(f + 1) * d];
        for (k, &slab) in self.cp_slabs.iter().enumerate() {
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
        for block in &self.text_blocks {
            let w = &params.w1[block.slab * d * H..(block.slab + 1) * d * H];
            let sentence = |p: usize| match self.pairs[p].source {
                Source::Text(s) => &self.text[s * d..(s + 1) * d],
                Source::Cp(_) => unreachable!("text blocks hold text pairs only"),
            };
            let mut p = block.pairs.start;
            while p + ROWS <= block.pairs.end {
                let out = kernels.rows_times(std::array::from_fn(|r| sentence(p + r)), w);
                b.p[p * H..(p + ROWS) * H].copy_from_slice(out.as_flattened());
                p += ROWS;
            }
            for p in p..block.pairs.end {
                b.p[p * H..(p + 1) * H].copy_from_slice(&kernels.row_times(sentence(p), w));
            }
        }
        for (p, pair) in self.pairs.iter().enumerate() {
            if let Source::Cp(c) = pair.source {
                let k = self.cp_slab_of_pair[p];
                let out = short_row_times(
                    kernels,
                    &self.cp_feats[c],
                    &b.m_cp[k * CP_FEATURES * H..(k + 1) * CP_FEATURES * H],
                );
                b.p[p * H..(p + 1) * H].copy_from_slice(&out);
            }
        }
        for i in 0..self.n {
            let mut acc: [f32; H] = params.b1[..H].try_into().expect("b1 has 8 entries");
            for &(p, c) in &self.l1[self.l1_start[i]..self.l1_start[i + 1]] {
                axpy(kernels, &mut acc, c, &b.p[p * H..(p + 1) * H]);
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
        for run in &self.l2_runs {
            let w: [f32; H * H] = params.w2[run.slab * H * H..(run.slab + 1) * H * H]
                .try_into()
                .expect("8×8 slabs");
            for m in &self.l2[run.messages.clone()] {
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
        let mut b3 = [0f32; C_PADDED];
        b3[..C].copy_from_slice(&params.b3[..C]);
        let mut loss = 0f64;
        let mut correct = 0usize;
        for i in 0..self.n {
            let x = &b.h2[i * H..(i + 1) * H];
            let mut z = b3;
            for (&xk, w) in x.iter().zip(&w3) {
                for (zc, &w) in z.iter_mut().zip(w) {
                    *zc = kernels.mul_add(xk, w, *zc);
                }
            }
            let (arg, max) =
                z[..C]
                    .iter()
                    .enumerate()
                    .fold((0, f32::NEG_INFINITY), |(ai, am), (j, &v)| {
                        if v > am { (j, v) } else { (ai, am) }
                    });
            let label = self.labels[i];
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
        Eval {
            loss: (loss / self.n as f64) as f32,
            accuracy: correct as f32 / self.n as f32,
        }
    }

    /// Backward pass after [`Self::forward`] with the same `params`: writes dLoss/dθ into
    /// `grads` (overwriting it).
    pub fn backward(&mut self, params: &Params, grads: &mut Params) {
        on_widest_simd(BackwardPass {
            net: self,
            params,
            grads,
        });
    }

    #[inline(always)]
    fn backward_with<K: Kernels>(&mut self, params: &Params, grads: &mut Params, kernels: K) {
        let d = self.dim;
        let n = self.n;
        let b = &mut self.buf;
        grads.fill_zero();
        let inv_n = 1.0 / n as f32;
        // Softmax cross-entropy: dz = (softmax − onehot) / n, from the forward's softmax.
        for i in 0..n {
            let z = &mut b.z[i * C..(i + 1) * C];
            for v in z.iter_mut() {
                *v *= inv_n;
            }
            z[self.labels[i]] -= inv_n;
        }
        // Classifier (with Wᵀ so the products are row operations).
        let mut w3t = [[0f32; H]; C];
        for k in 0..H {
            for c in 0..C {
                w3t[c][k] = params.w3[k * C + c];
            }
        }
        // The classifier's gradients sum in local rows padded to two registers: summed in
        // `grads` itself, every node's update waited on the last one's store.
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
        grads.b3.copy_from_slice(&gb3[..C]);
        for (g, row) in grads.w3.chunks_exact_mut(C).zip(&gw3) {
            g.copy_from_slice(&row[..C]);
        }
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
        grads.b2.copy_from_slice(&gb2);
        // A run at a time, as in the forward pass: the slab's gradient sums in registers, and
        // its transposed weights stay in them.
        b.da1.fill(0.0);
        for run in &self.l2_runs {
            let (slab, wt) = (run.slab, &w2t[run.slab]);
            let messages = &self.l2[run.messages.clone()];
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
            for (g, v) in grads.w2[slab * H * H..(slab + 1) * H * H]
                .iter_mut()
                .zip(gw.as_flattened())
            {
                *g += v;
            }
            // da1[src] += coef · dh[dst] · W_rᵀ, a row times Wᵀ (the forward's kernel).
            for m in messages {
                let da = short_row_times(kernels, &scaled_dh(m), wt);
                for (a, v) in b.da1[m.src * H..(m.src + 1) * H].iter_mut().zip(da) {
                    *a += v;
                }
            }
        }
        // ReLU (da1 becomes dL/dh1), then layer 1 into the pair products, gathered by pair so
        // that no add waits on the last one's store.
        for (d, &h) in b.da1.iter_mut().zip(&b.h1) {
            *d = if h > 0.0 { *d } else { 0.0 };
        }
        let mut gb1 = [0f32; H];
        for dh in b.da1.chunks_exact(H) {
            for (g, v) in gb1.iter_mut().zip(dh) {
                *g += v;
            }
        }
        for (p, dp) in b.dp.chunks_exact_mut(H).enumerate() {
            let mut acc = [0f32; H];
            for &(i, c) in &self.users[self.users_start[p]..self.users_start[p + 1]] {
                axpy(kernels, &mut acc, c, &b.da1[i * H..(i + 1) * H]);
            }
            dp.copy_from_slice(&acc);
        }
        grads.b1.copy_from_slice(&gb1);
        // dW_slab = Tᵀ · dP.
        for block in &self.text_blocks {
            kernels.add_outer_products(
                &mut grads.w1[block.slab * d * H..(block.slab + 1) * d * H],
                &self.text,
                &block.sentences,
                &b.dp[block.pairs.start * H..block.pairs.end * H],
            );
        }
        b.dm_cp.fill(0.0);
        for (p, pair) in self.pairs.iter().enumerate() {
            if let Source::Cp(c) = pair.source {
                let g: [f32; H] = b.dp[p * H..(p + 1) * H].try_into().expect("8 channels");
                let k = self.cp_slab_of_pair[p];
                outer_add(
                    kernels,
                    &mut b.dm_cp[k * CP_FEATURES * H..(k + 1) * CP_FEATURES * H],
                    &self.cp_feats[c],
                    &g,
                );
            }
        }
        // Through M_r = W_up · W_r: dW_r += W_upᵀ dM_r, dW_up += dM_r W_rᵀ. One pass over
        // each slab's rows does both: row i of dW_r gains W_upᵀ[i] · dM_r, and row i of
        // dW_upᵀ gains W_r[i] · dM_rᵀ, both 8-lane row products (dW_up by columns would be
        // a horizontal sum per entry). dW_upᵀ is transposed into place once at the end.
        for (i, row) in b.up_t.chunks_exact_mut(CP_FEATURES).enumerate() {
            for (f, u) in row.iter_mut().enumerate() {
                *u = params.w_up[f * d + i];
            }
        }
        b.dup_t.fill(0.0);
        for (k, &slab) in self.cp_slabs.iter().enumerate() {
            let dm = &b.dm_cp[k * CP_FEATURES * H..(k + 1) * CP_FEATURES * H];
            // dM_rᵀ, `[8][8]` with the features padded to a register.
            let mut dm_t = [0f32; H * H];
            for f in 0..CP_FEATURES {
                for j in 0..H {
                    dm_t[j * H + f] = dm[f * H + j];
                }
            }
            let w = &params.w1[slab * d * H..(slab + 1) * d * H];
            let gw = &mut grads.w1[slab * d * H..(slab + 1) * d * H];
            let rows = gw
                .chunks_exact_mut(H)
                .zip(w.chunks_exact(H))
                .zip(b.up_t.chunks_exact(CP_FEATURES))
                .zip(b.dup_t.chunks_exact_mut(H));
            for (((gw_row, w_row), up_row), dup_row) in rows {
                let gw_row: &mut [f32; H] = gw_row.try_into().expect("rows of 8");
                let dup_row: &mut [f32; H] = dup_row.try_into().expect("rows of 8");
                for (g, v) in gw_row.iter_mut().zip(short_row_times(kernels, up_row, dm)) {
                    *g += v;
                }
                for (g, v) in dup_row
                    .iter_mut()
                    .zip(short_row_times(kernels, w_row, &dm_t))
                {
                    *g += v;
                }
            }
        }
        for (i, row) in b.dup_t.chunks_exact(H).enumerate() {
            for (f, &g) in row[..CP_FEATURES].iter().enumerate() {
                grads.w_up[f * d + i] = g;
            }
        }
    }
}

/// Runs `pass` compiled for AVX2 and FMA when the CPU has them (pulp checks once, at run
/// time), else as built (SSE2 on x86-64). The passes are plain loops that LLVM vectorises;
/// inlined into pulp's AVX2 function they get 8-wide registers, one per 8-channel row, and
/// fused multiply-adds. (A closure would not do: it stays a function of its own, compiled
/// without the features.)
#[inline(always)]
fn on_widest_simd<P: Pass>(pass: P) -> P::Output {
    #[cfg(target_arch = "x86_64")]
    if let Some(avx2) = pulp::x86::V3::try_new() {
        return avx2.vectorize(WithKernel(pass, Fma(avx2)));
    }
    pass.run(Portable)
}

/// One pass over the batch, given the CPU's kernels.
trait Pass {
    type Output;
    fn run<K: Kernels>(self, kernels: K) -> Self::Output;
}

struct WithKernel<P, K>(P, K);

impl<P: Pass, K: Kernels> pulp::NullaryFnOnce for WithKernel<P, K> {
    type Output = P::Output;
    #[inline(always)]
    fn call(self) -> P::Output {
        self.0.run(self.1)
    }
}

/// Rows [`Kernels::rows_times`] takes at once.
const ROWS: usize = 4;

/// The arithmetic that differs by CPU.
trait Kernels: Copy {
    /// `x · W` for `W` `[k][8]` with `k` from tens to hundreds: layer 1's products, most of
    /// an epoch.
    fn row_times(self, x: &[f32], w: &[f32]) -> [f32; H];
    /// [`Self::row_times`] of [`ROWS`] rows of one length against the same `W`.
    fn rows_times(self, xs: [&[f32]; ROWS], w: &[f32]) -> [[f32; H]; ROWS];
    /// `G += Σ_j t_jᵀ g_j` for `G` `[dim][8]`, `t_j` row `sentences[j]` of `text` (`[_][dim]`)
    /// and `g_j` row j of `g` (`[len(sentences)][8]`): a text block's weight gradient.
    fn add_outer_products(self, gw: &mut [f32], text: &[f32], sentences: &[usize], g: &[f32]);
    /// `a · b + c`, in one fused instruction where the CPU has one (the small products of
    /// layer 2 and the classifier are bound by instruction count, not memory).
    fn mul_add(self, a: f32, b: f32, c: f32) -> f32;
}

#[derive(Clone, Copy)]
struct Portable;

impl Kernels for Portable {
    #[inline(always)]
    fn row_times(self, x: &[f32], w: &[f32]) -> [f32; H] {
        short_row_times(self, x, w)
    }

    #[inline(always)]
    fn rows_times(self, xs: [&[f32]; ROWS], w: &[f32]) -> [[f32; H]; ROWS] {
        xs.map(|x| short_row_times(self, x, w))
    }

    #[inline(always)]
    fn add_outer_products(self, gw: &mut [f32], text: &[f32], sentences: &[usize], g: &[f32]) {
        let dim = gw.len() / H;
        for (&s, g) in sentences.iter().zip(g.chunks_exact(H)) {
            outer_add(
                self,
                gw,
                &text[s * dim..(s + 1) * dim],
                g.try_into().expect("rows of 8"),
            );
        }
    }

    #[inline(always)]
    fn mul_add(self, a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
}

/// [`row_times`] with one 8-lane fused multiply-add per row.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct Fma(pulp::x86::V3);

#[cfg(target_arch = "x86_64")]
impl Kernels for Fma {
    #[inline(always)]
    fn row_times(self, x: &[f32], w: &[f32]) -> [f32; H] {
        use pulp::bytemuck::cast;
        let simd = self.0;
        let (rows, _) = w.as_chunks::<H>();
        debug_assert_eq!(x.len(), rows.len());
        // Eight independent sums: a fused multiply-add's latency is four cycles and two
        // can start per cycle.
        let mut acc = [simd.splat_f32x8(0.0); 8];
        let (x8, x_rest) = x.as_chunks::<8>();
        let (w8, w_rest) = rows.as_chunks::<8>();
        for (xq, wq) in x8.iter().zip(w8) {
            for u in 0..8 {
                acc[u] = simd.mul_add_f32x8(simd.splat_f32x8(xq[u]), cast(wq[u]), acc[u]);
            }
        }
        for (u, (&xi, wr)) in x_rest.iter().zip(w_rest).enumerate() {
            acc[u] = simd.mul_add_f32x8(simd.splat_f32x8(xi), cast(*wr), acc[u]);
        }
        let add = |a, b| simd.add_f32x8(a, b);
        let quarter = |q: usize| add(acc[2 * q], acc[2 * q + 1]);
        cast(add(
            add(quarter(0), quarter(1)),
            add(quarter(2), quarter(3)),
        ))
    }

    /// One load of each row of `W` serves four products (the single-row kernel is bound by
    /// loads: one of `W` and one broadcast per multiply-add); two sums per product, even and
    /// odd inputs, keep eight multiply-adds in flight.
    #[inline(always)]
    fn rows_times(self, xs: [&[f32]; ROWS], w: &[f32]) -> [[f32; H]; ROWS] {
        use pulp::bytemuck::cast;
        let simd = self.0;
        let (rows, _) = w.as_chunks::<H>();
        let len = rows.len();
        let xs = xs.map(|x| {
            debug_assert_eq!(x.len(), len);
            &x[..len]
        });
        let mut acc = [[simd.splat_f32x8(0.0); 2]; ROWS];
        let (w2, w_rest) = rows.as_chunks::<2>();
        for (t, wq) in w2.iter().enumerate() {
            let (w0, w1) = (cast(wq[0]), cast(wq[1]));
            for (a, x) in acc.iter_mut().zip(xs) {
                a[0] = simd.mul_add_f32x8(simd.splat_f32x8(x[2 * t]), w0, a[0]);
                a[1] = simd.mul_add_f32x8(simd.splat_f32x8(x[2 * t + 1]), w1, a[1]);
            }
        }
        if let [wr] = w_rest {
            for (a, x) in acc.iter_mut().zip(xs) {
                a[0] = simd.mul_add_f32x8(simd.splat_f32x8(x[len - 1]), cast(*wr), a[0]);
            }
        }
        acc.map(|[even, odd]| cast(simd.add_f32x8(even, odd)))
    }

    /// Eight input channels at a time, over the sentences: eight sums in registers, each
    /// gaining one multiply-add per sentence, read from the sentence rows themselves (not
    /// from a transposed copy per block: those were nearly five times the text, and more than
    /// a core's L2).
    #[inline(always)]
    fn add_outer_products(self, gw: &mut [f32], text: &[f32], sentences: &[usize], g: &[f32]) {
        use pulp::bytemuck::cast;
        let simd = self.0;
        let dim = gw.len() / H;
        let (g_rows, _) = g.as_chunks::<H>();
        let (gw_rows, _) = gw.as_chunks_mut::<H>();
        let (tiles, rest) = gw_rows.as_chunks_mut::<8>();
        for (t, tile) in tiles.iter_mut().enumerate() {
            let mut acc = [simd.splat_f32x8(0.0); 8];
            for (&s, &g) in sentences.iter().zip(g_rows) {
                let start = s * dim + t * 8;
                let x: &[f32; 8] = text[start..start + 8].try_into().expect("8 channels");
                let g = cast(g);
                for (a, &xq) in acc.iter_mut().zip(x) {
                    *a = simd.mul_add_f32x8(simd.splat_f32x8(xq), g, *a);
                }
            }
            for (row, a) in tile.iter_mut().zip(acc) {
                *row = cast(simd.add_f32x8(cast(*row), a));
            }
        }
        let done = tiles.len() * 8;
        for (&s, g) in sentences.iter().zip(g_rows) {
            let x = &text[s * dim + done..(s + 1) * dim];
            outer_add(self, rest.as_flattened_mut(), x, g);
        }
    }

    /// Inlined into the AVX2 + FMA function, loops of it vectorise to `vfmadd`.
    #[inline(always)]
    fn mul_add(self, a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

struct ForwardPass<'a> {
    net: &'a mut FastRgcn,
    params: &'a Params,
}

impl Pass for ForwardPass<'_> {
    type Output = Eval;
    #[inline(always)]
    fn run<K: Kernels>(self, kernels: K) -> Eval {
        self.net.forward_with(self.params, kernels)
    }
}

struct BackwardPass<'a> {
    net: &'a mut FastRgcn,
    params: &'a Params,
    grads: &'a mut Params,
}

impl Pass for BackwardPass<'_> {
    type Output = ();
    #[inline(always)]
    fn run<K: Kernels>(self, kernels: K) {
        self.net.backward_with(self.params, self.grads, kernels);
    }
}

struct AdamStep<'a> {
    adam: &'a mut Adam,
    params: &'a mut Params,
    grads: &'a Params,
}

impl Pass for AdamStep<'_> {
    type Output = ();
    #[inline(always)]
    fn run<K: Kernels>(self, _: K) {
        self.adam.step_inlined(self.params, self.grads);
    }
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

/// `x · W` for a row `x` of length `k` and `W` `[k][8]`: the passes call it for the short
/// products (layer 2's, the cp nodes'), and [`Portable`] for the long ones too.
#[inline(always)]
fn short_row_times<K: Kernels>(kernels: K, x: &[f32], w: &[f32]) -> [f32; H] {
    // Vectorised along the 8 outputs (contiguous; across rows would need strided gathers,
    // measured 3x slower), with four independent accumulators so consecutive rows do not
    // wait on one add's latency.
    let (rows, _) = w.as_chunks::<H>();
    debug_assert_eq!(x.len(), rows.len());
    let mut acc = [[0f32; H]; 4];
    let (x4, x_rest) = x.as_chunks::<4>();
    let (w4, w_rest) = rows.as_chunks::<4>();
    for (xq, wq) in x4.iter().zip(w4) {
        for u in 0..4 {
            for j in 0..H {
                acc[u][j] = kernels.mul_add(xq[u], wq[u][j], acc[u][j]);
            }
        }
    }
    for (&xi, wr) in x_rest.iter().zip(w_rest) {
        for j in 0..H {
            acc[0][j] = kernels.mul_add(xi, wr[j], acc[0][j]);
        }
    }
    std::array::from_fn(|j| (acc[0][j] + acc[1][j]) + (acc[2][j] + acc[3][j]))
}

/// `acc += c · x` for rows of 8.
#[inline(always)]
fn axpy<K: Kernels>(kernels: K, acc: &mut [f32], c: f32, x: &[f32]) {
    let acc: &mut [f32; H] = acc.try_into().expect("rows of 8");
    let x: &[f32; H] = x.try_into().expect("rows of 8");
    for j in 0..H {
        acc[j] = kernels.mul_add(c, x[j], acc[j]);
    }
}

/// `G += xᵀ g` for `G` `[len(x)][8]`.
#[inline(always)]
fn outer_add<K: Kernels>(kernels: K, gw: &mut [f32], x: &[f32], g: &[f32; H]) {
    let (rows, _) = gw.as_chunks_mut::<H>();
    for (&xi, row) in x.iter().zip(rows) {
        axpy(kernels, row, xi, g);
    }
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

/// One Adam update of a parameter array (plain indexed loop so it vectorises).
#[inline(always)]
fn adam_update(
    p: &mut [f32],
    g: &[f32],
    m: &mut [f32],
    v: &mut [f32],
    step: f32,
    inv_sqrt_bc2: f32,
) {
    let n = p.len();
    let (g, m, v) = (&g[..n], &mut m[..n], &mut v[..n]);
    for i in 0..n {
        let gi = below_to_zero(g[i], NEGLIGIBLE_GRADIENT);
        let mi = Adam::BETA1 * m[i] + (1.0 - Adam::BETA1) * gi;
        let vi = Adam::BETA2 * v[i] + (1.0 - Adam::BETA2) * gi * gi;
        m[i] = below_to_zero(mi, f32::MIN_POSITIVE);
        v[i] = below_to_zero(vi, f32::MIN_POSITIVE);
        p[i] -= step * mi / (vi.sqrt() * inv_sqrt_bc2 + Adam::EPS);
    }
}

/// Adam with PyTorch's defaults (β = 0.9, 0.999, ε = 1e-8, no weight decay), as the
/// reference run used.
pub struct Adam {
    lr: f32,
    t: i32,
    m: Params,
    v: Params,
}

impl Adam {
    pub const BETA1: f32 = 0.9;
    pub const BETA2: f32 = 0.999;
    pub const EPS: f32 = 1e-8;

    pub fn new(params: &Params, lr: f32) -> Self {
        Self {
            lr,
            t: 0,
            m: params.zeros_like(),
            v: params.zeros_like(),
        }
    }

    pub fn step(&mut self, params: &mut Params, grads: &Params) {
        on_widest_simd(AdamStep {
            adam: self,
            params,
            grads,
        });
    }

    #[inline(always)]
    fn step_inlined(&mut self, params: &mut Params, grads: &Params) {
        self.t += 1;
        let bc1 = 1.0 - Self::BETA1.powi(self.t);
        let bc2 = 1.0 - Self::BETA2.powi(self.t);
        let step = self.lr / bc1;
        let inv_sqrt_bc2 = 1.0 / bc2.sqrt();
        for (((p, g), m), v) in params
            .slices_mut()
            .into_iter()
            .zip(grads.slices())
            .zip(self.m.slices_mut())
            .zip(self.v.slices_mut())
        {
            adam_update(p, g, m, v, step, inv_sqrt_bc2);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform in [−0.5, 0.5), seeded.
    fn uniform() -> impl FnMut() -> f32 {
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5
        }
    }

    /// The CPU's AVX2 + FMA, or `None` (said on stderr) where the portable kernels are the
    /// only ones used, so there is nothing to compare.
    #[cfg(target_arch = "x86_64")]
    fn fma_cpu() -> Option<pulp::x86::V3> {
        let avx2 = pulp::x86::V3::try_new();
        if avx2.is_none() {
            eprintln!("no AVX2 + FMA on this CPU: the portable kernels are the only ones used");
        }
        avx2
    }

    /// The passes are one source compiled twice; the kernels differ in arithmetic (fused
    /// multiply-adds) and in the order of their sums, so they are what must agree.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_fma_kernels_agree_with_the_portable_ones() {
        let Some(avx2) = fma_cpu() else { return };
        let mut next = uniform();
        for len in [0, 1, 5, 7, 8, 9, 15, 63, 384] {
            let x: Vec<f32> = (0..len).map(|_| next()).collect();
            let w: Vec<f32> = (0..len * H).map(|_| next()).collect();
            let xs: Vec<Vec<f32>> = (0..ROWS)
                .map(|_| (0..len).map(|_| next()).collect())
                .collect();
            let xs: [&[f32]; ROWS] = std::array::from_fn(|r| xs[r].as_slice());
            let single = (
                Portable.row_times(&x, &w),
                avx2.vectorize(|| Fma(avx2).row_times(&x, &w)),
            );
            let quads = (
                Portable.rows_times(xs, &w),
                avx2.vectorize(|| Fma(avx2).rows_times(xs, &w)),
            );
            let cases = std::iter::once((x.as_slice(), single.0, single.1))
                .chain((0..ROWS).map(|r| (xs[r], quads.0[r], quads.1[r])));
            for (x, portable, fused) in cases {
                for j in 0..H {
                    let scale: f32 = (0..len).map(|i| (x[i] * w[i * H + j]).abs()).sum();
                    let diff = (portable[j] - fused[j]).abs();
                    assert!(
                        diff <= 1e-6 * scale.max(1.0),
                        "len {len} channel {j}: {} vs {}",
                        portable[j],
                        fused[j]
                    );
                }
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn both_outer_product_kernels_match_an_f64_sum() {
        let Some(avx2) = fma_cpu() else { return };
        let mut next = uniform();
        // Widths with and without a remainder of channels; blocks of one and of several
        // sentences, some repeated.
        for dim in [3, 8, 13, 384] {
            let text: Vec<f32> = (0..5 * dim).map(|_| next()).collect();
            for sentences in [vec![2], vec![0, 4, 1], vec![3, 3, 0, 1, 2, 4, 4, 0, 2]] {
                let g: Vec<f32> = (0..sentences.len() * H).map(|_| next()).collect();
                let start: Vec<f32> = (0..dim * H).map(|_| next()).collect();
                let mut portable = start.clone();
                Portable.add_outer_products(&mut portable, &text, &sentences, &g);
                let mut fused = start.clone();
                avx2.vectorize(|| Fma(avx2).add_outer_products(&mut fused, &text, &sentences, &g));
                for i in 0..dim {
                    for c in 0..H {
                        let exact: f64 = f64::from(start[i * H + c])
                            + sentences
                                .iter()
                                .enumerate()
                                .map(|(j, &s)| {
                                    f64::from(text[s * dim + i]) * f64::from(g[j * H + c])
                                })
                                .sum::<f64>();
                        for (kernel, got) in
                            [("portable", portable[i * H + c]), ("fma", fused[i * H + c])]
                        {
                            assert!(
                                (f64::from(got) - exact).abs() <= 1e-6,
                                "{kernel}, dim {dim}, {sentences:?}, channel {i} output {c}: {got} vs {exact}"
                            );
                        }
                    }
                }
            }
        }
    }
}
