//! Building blocks of a transformer encoder forward pass over *packed* token rows: the
//! sentences of a batch lie one after another in one `[tokens][width]` row-major buffer, with
//! no padding, and a list of spans says which rows belong to which sentence.
//!
//! Why: the dense layers are most of the work, and run on all of a batch's tokens at once they
//! are a few large matrix products ([`super::dense`], spread over the cores) instead of one
//! small one per sentence; padding costs nothing because there is none; and what burn runs as a
//! dozen separate tensor ops (bias, GELU, residual, LayerNorm, masked softmax) is one pass
//! over each row here. Nothing here knows BERT: an encoder of another family (MPNet's relative
//! position bias goes through [`attention`]'s `bias`) builds on the same pieces.

use std::ops::Range;
use std::sync::LazyLock;

use rayon::prelude::*;

use crate::ml::fastmath::exp_nonpositive;

/// Rows handed to one rayon task by the row-wise passes: small enough to share a short batch
/// between the cores, large enough that scheduling costs nothing next to the work.
const ROWS_PER_TASK: usize = 16;

/// LayerNorm's scale, shift and epsilon.
pub(crate) struct Norm {
    pub gamma: Vec<f32>,
    pub beta: Vec<f32>,
    pub eps: f32,
}

impl Norm {
    #[inline(always)]
    fn row(&self, row: &mut [f32]) {
        let n = row.len() as f32;
        let mean = lane_sum(row, |v| v) / n;
        let var = lane_sum(row, |v| (v - mean) * (v - mean)) / n;
        let inv = 1.0 / (var + self.eps).sqrt();
        for ((v, g), b) in row.iter_mut().zip(&self.gamma).zip(&self.beta) {
            *v = (*v - mean) * inv * g + b;
        }
    }

    /// Every row of `x` normalised in place.
    pub fn forward(&self, x: &mut [f32]) {
        let d = self.gamma.len();
        x.par_chunks_mut(d * ROWS_PER_TASK).for_each(|rows| {
            let residual = None;
            let norm = self;
            pulp::Arch::new().dispatch(NormRows {
                norm,
                rows,
                residual,
            });
        });
    }

    /// `x = LayerNorm(x + residual)`, row by row (a post-LN residual connection).
    pub fn add_forward(&self, x: &mut [f32], residual: &[f32]) {
        let d = self.gamma.len();
        x.par_chunks_mut(d * ROWS_PER_TASK)
            .zip(residual.par_chunks(d * ROWS_PER_TASK))
            .for_each(|(rows, res)| {
                let residual = Some(res);
                let norm = self;
                pulp::Arch::new().dispatch(NormRows {
                    norm,
                    rows,
                    residual,
                });
            });
    }
}

/// LayerNorm over some rows, compiled for the widest vectors the CPU has (AVX-512 or AVX2,
/// chosen at run time; a closure would stay a function of its own, compiled without those
/// features).
struct NormRows<'a> {
    norm: &'a Norm,
    rows: &'a mut [f32],
    residual: Option<&'a [f32]>,
}

impl pulp::WithSimd for NormRows<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let d = self.norm.gamma.len();
        for (i, r) in self.rows.chunks_exact_mut(d).enumerate() {
            if let Some(res) = self.residual {
                for (v, s) in r.iter_mut().zip(&res[i * d..][..d]) {
                    *v += s;
                }
            }
            self.norm.row(r);
        }
    }
}

/// `Σ f(x)` in eight running sums (whole-vector adds, where one running sum would be a chain
/// of dependent scalar ones).
#[allow(clippy::needless_range_loop)] // lane loops become vector operations, as in `gelu_block`
#[inline(always)]
fn lane_sum(x: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    let (x8, rest) = x.as_chunks::<8>();
    let mut acc = [0f32; 8];
    for x in x8 {
        for l in 0..8 {
            acc[l] += f(x[l]);
        }
    }
    let tail: f32 = rest.iter().map(|&v| f(v)).sum();
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

/// `erf(x) / x` as a Chebyshev series in `s = x²/8 − 1` over `x² ∈ [0, 16]`, its coefficients
/// computed once from libm's double-precision `erf` at the Chebyshev nodes (interpolation,
/// which for a function this smooth is within rounding of the best fit).
const ERF_TERMS: usize = 22;
static ERF_SERIES: LazyLock<[f32; ERF_TERMS]> = LazyLock::new(|| {
    let n = ERF_TERMS;
    let nodes: Vec<(f64, f64)> = (0..n)
        .map(|k| {
            let theta = std::f64::consts::PI * (k as f64 + 0.5) / n as f64;
            let x = (8.0 * (theta.cos() + 1.0)).sqrt();
            (theta, libm::erf(x) / x)
        })
        .collect();
    let mut c = [0f32; ERF_TERMS];
    for (j, c) in c.iter_mut().enumerate() {
        let sum: f64 = nodes
            .iter()
            .map(|(theta, f)| f * (j as f64 * theta).cos())
            .sum();
        let scale = if j == 0 { 1.0 } else { 2.0 };
        *c = (scale * sum / n as f64) as f32;
    }
    c
});

/// Lanes the GELU pass computes side by side: four AVX2 vectors, so four of the series'
/// recurrences are in flight while each step waits on the last (two left the multiply-adds
/// waiting; eight ran out of registers and were slower).
const LANES: usize = 32;

/// The exact (erf) GELU, `x · Φ(x)`, in place: within 1e-6 of the double-precision value
/// (`gelu_is_within_a_millionth_of_the_exact_one`). Past `|x| = 4√2` erf is 1 to within 2e-8
/// and the argument is clamped there.
///
/// Always inlined, so it runs with its caller's vectors: the dense layer's tasks, compiled for
/// AVX2 and FMA, apply it to each tile they finish.
#[inline(always)]
pub(crate) fn gelu(x: &mut [f32]) {
    gelu_chunk(x, &ERF_SERIES);
}

#[inline(always)]
fn gelu_chunk(x: &mut [f32], c: &[f32; ERF_TERMS]) {
    let mut blocks = x.chunks_exact_mut(LANES);
    for block in &mut blocks {
        let block: &mut [f32; LANES] = block.try_into().expect("LANES wide");
        gelu_block(block, c);
    }
    let rest = blocks.into_remainder();
    if !rest.is_empty() {
        let mut block = [0f32; LANES];
        block[..rest.len()].copy_from_slice(rest);
        gelu_block(&mut block, c);
        let n = rest.len();
        rest.copy_from_slice(&block[..n]);
    }
}

// Lane loops over fixed-size arrays are what LLVM turns into whole-vector operations.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn gelu_block(x: &mut [f32; LANES], c: &[f32; ERF_TERMS]) {
    let mut t = [0f32; LANES]; // x / √2, clamped
    let mut s = [0f32; LANES];
    for l in 0..LANES {
        t[l] = (x[l] * std::f32::consts::FRAC_1_SQRT_2).clamp(-4.0, 4.0);
        s[l] = t[l] * t[l] * 0.125 - 1.0;
    }
    // Clenshaw's recurrence, stable in single precision; one fused multiply-add per step on
    // CPUs that have them (all that the vector paths run on; elsewhere libm's `fmaf`, exact but
    // slow).
    let (mut b1, mut b2) = ([0f32; LANES], [0f32; LANES]);
    for &cj in c[1..].iter().rev() {
        for l in 0..LANES {
            let b = (2.0 * s[l]).mul_add(b1[l], cj - b2[l]);
            b2[l] = b1[l];
            b1[l] = b;
        }
    }
    for l in 0..LANES {
        let erf = t[l] * (c[0] + s[l] * b1[l] - b2[l]);
        x[l] = 0.5 * x[l] * (1.0 + erf);
    }
}

/// Scaled dot-product self-attention of every sentence with itself, head by head.
///
/// `qkv` holds each token's query, key and value side by side (`[tokens][3 · width]`, each
/// `width = heads · head_dim` wide, heads contiguous within it); `bias(head, j − i)` is added
/// to the score of query `i` for key `j` (BERT: none; MPNet: its relative position bias).
/// Only a sentence's own tokens take part, which is what a padding mask does in a padded
/// batch.
///
/// # Shapes
/// - qkv: `[tokens][3 · heads · head_dim]`
/// - output: `[tokens][heads · head_dim]`
pub(crate) fn attention<B>(qkv: &[f32], spans: &[Range<usize>], heads: usize, bias: B) -> Vec<f32>
where
    B: Fn(usize, isize) -> f32 + Sync,
{
    let width = qkv.len() / spans.last().map_or(1, |s| s.end.max(1)) / 3;
    let head_dim = width / heads;
    let scale = 1.0 / (head_dim as f32).sqrt();
    let mut out = vec![0f32; spans.last().map_or(0, |s| s.end) * width];
    let mut parts = Vec::with_capacity(spans.len());
    let mut rest = out.as_mut_slice();
    for span in spans {
        let (part, tail) = rest.split_at_mut(span.len() * width);
        parts.push(part);
        rest = tail;
    }
    parts.into_par_iter().zip(spans).for_each(|(out, span)| {
        let pass = SentenceAttention {
            rows: &qkv[span.start * 3 * width..span.end * 3 * width],
            out,
            heads,
            head_dim,
            scale,
            bias: &bias,
        };
        pulp::Arch::new().dispatch(pass);
    });
    out
}

/// One sentence's attention, compiled for the widest vectors the CPU has (as [`NormRows`]).
struct SentenceAttention<'a, B> {
    rows: &'a [f32],    // [len][3 · width]
    out: &'a mut [f32], // [len][width]
    heads: usize,
    head_dim: usize,
    scale: f32,
    bias: &'a B,
}

impl<B: Fn(usize, isize) -> f32> pulp::WithSimd for SentenceAttention<'_, B> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let Self {
            rows,
            out,
            heads,
            head_dim,
            scale,
            bias,
        } = self;
        let width = heads * head_dim;
        let len = rows.len() / (3 * width);
        // The keys as columns (`[width][padded]`, head h's in rows h · head_dim ..), so one
        // query's scores come out as whole vectors of keys, not as one dot product per key,
        // each ending in a horizontal sum.
        let padded = len.next_multiple_of(KEY_LANES);
        let mut keys = vec![0f32; width * padded];
        for (j, row) in rows.chunks_exact(3 * width).enumerate() {
            for (column, &k) in keys.chunks_exact_mut(padded).zip(&row[width..2 * width]) {
                column[j] = k;
            }
        }
        let mut scores = vec![0f32; padded];
        for h in 0..heads {
            let (q0, v0) = (h * head_dim, 2 * width + h * head_dim);
            let keys = &keys[h * head_dim * padded..][..head_dim * padded];
            for i in 0..len {
                let q = &rows[i * 3 * width + q0..][..head_dim];
                key_scores(q, keys, &mut scores);
                let scores = &mut scores[..len];
                let mut max = f32::NEG_INFINITY;
                for (j, score) in scores.iter_mut().enumerate() {
                    *score = *score * scale + bias(h, j as isize - i as isize);
                    max = max.max(*score);
                }
                for score in scores.iter_mut() {
                    *score = exp_nonpositive(*score - max);
                }
                let inv_sum = 1.0 / scores.iter().sum::<f32>();
                let ctx = &mut out[i * width + h * head_dim..][..head_dim];
                let value = |j: usize| &rows[j * 3 * width + v0..][..head_dim];
                // Four values a pass over the context: one load and store of it per four keys.
                let (quads, rest) = scores.as_chunks::<4>();
                for (t, p) in quads.iter().enumerate() {
                    let p = p.map(|p| p * inv_sum);
                    let v: [&[f32]; 4] = std::array::from_fn(|u| value(4 * t + u));
                    for (c, ((a, b), (e, f))) in ctx
                        .iter_mut()
                        .zip(v[0].iter().zip(v[1]).zip(v[2].iter().zip(v[3])))
                    {
                        *c += (p[0] * a + p[1] * b) + (p[2] * e + p[3] * f);
                    }
                }
                for (j, &p) in rest.iter().enumerate() {
                    let p = p * inv_sum;
                    for (c, v) in ctx.iter_mut().zip(value(4 * quads.len() + j)) {
                        *c += p * v;
                    }
                }
            }
        }
    }
}

/// Keys one vector of scores covers.
const KEY_LANES: usize = 8;

/// `scores[j] = q · k_j` for the keys held as columns of `keys` (`[q.len()][scores.len()]`),
/// [`KEY_LANES`] keys at a time; even and odd components sum apart, so two additions are in
/// flight per vector of keys.
#[allow(clippy::needless_range_loop)] // lane loops become vector operations, as in `gelu_block`
#[inline(always)]
fn key_scores(q: &[f32], keys: &[f32], scores: &mut [f32]) {
    let padded = scores.len();
    for (block, out) in scores.chunks_exact_mut(KEY_LANES).enumerate() {
        let column = |d: usize| -> &[f32; KEY_LANES] {
            keys[d * padded + block * KEY_LANES..][..KEY_LANES]
                .try_into()
                .expect("KEY_LANES wide")
        };
        let (mut even, mut odd) = ([0f32; KEY_LANES], [0f32; KEY_LANES]);
        let (pairs, rest) = q.as_chunks::<2>();
        for (t, &[qa, qb]) in pairs.iter().enumerate() {
            let (a, b) = (column(2 * t), column(2 * t + 1));
            for l in 0..KEY_LANES {
                even[l] += qa * a[l];
                odd[l] += qb * b[l];
            }
        }
        if let [qa] = rest {
            let a = column(q.len() - 1);
            for l in 0..KEY_LANES {
                even[l] += qa * a[l];
            }
        }
        for l in 0..KEY_LANES {
            out[l] = even[l] + odd[l];
        }
    }
}

/// Mean of each sentence's token rows, L2-normalised (sentence-transformers' mean `Pooling`
/// and `Normalize`, with the same floors).
///
/// # Shapes
/// - x: `[tokens][width]`
/// - output: one `width` vector per span
pub(crate) fn mean_pool_normalize(
    x: &[f32],
    spans: &[Range<usize>],
    width: usize,
) -> Vec<Vec<f32>> {
    spans
        .iter()
        .map(|span| {
            let mut mean = vec![0f32; width];
            for row in x[span.start * width..span.end * width].chunks_exact(width) {
                for (m, v) in mean.iter_mut().zip(row) {
                    *m += v;
                }
            }
            let count = (span.len() as f32).max(1e-9);
            mean.iter_mut().for_each(|m| *m /= count);
            let norm = mean.iter().map(|m| m * m).sum::<f32>().sqrt().max(1e-12);
            mean.iter_mut().for_each(|m| *m /= norm);
            mean
        })
        .collect()
}

/// Consecutive spans of the given lengths.
pub(crate) fn spans(lengths: impl IntoIterator<Item = usize>) -> Vec<Range<usize>> {
    let mut start = 0;
    lengths
        .into_iter()
        .map(|len| {
            start += len;
            start - len..start
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gelu_is_within_a_millionth_of_the_exact_one() {
        let xs: Vec<f32> = (-12_000..=12_000).map(|i| i as f32 * 1e-3).collect();
        let mut got = xs.clone();
        gelu(&mut got);
        let worst = xs
            .iter()
            .zip(&got)
            .map(|(&x, &g)| {
                let x = f64::from(x);
                let exact = 0.5 * x * (1.0 + libm::erf(x / std::f64::consts::SQRT_2));
                (f64::from(g) - exact).abs()
            })
            .fold(0.0, f64::max);
        assert!(worst < 1e-6, "worst error {worst:e}");
    }

    #[test]
    fn attention_stays_within_each_sentence() {
        // Two sentences, one head of width 2. A sentence's output must not change when the
        // other sentence changes.
        let row = |q: [f32; 2], k: [f32; 2], v: [f32; 2]| [q, k, v].concat();
        let first = [
            row([1., 0.], [1., 0.], [1., 2.]),
            row([0., 1.], [0., 1.], [3., 4.]),
        ]
        .concat();
        let second = row([1., 1.], [2., 0.], [5., 6.]);
        let other = row([9., 9.], [9., 9.], [-7., 7.]);
        let spans = spans([2, 1]);
        let a = attention(&[first.clone(), second].concat(), &spans, 1, |_, _| 0.0);
        let b = attention(&[first, other].concat(), &spans, 1, |_, _| 0.0);
        assert_eq!(a[..4], b[..4]);
        // A sentence of one token attends only to itself: its value.
        assert_eq!(a[4..], [5., 6.]);
        // Query 0 scores key 0 higher than key 1, so its context leans to value 0.
        assert!(a[0] < 2.0 && a[0] > 1.0);
    }

    /// The vectorised pass against the textbook formula, on shapes that leave remainders: an
    /// odd head width, and sentences shorter and longer than one vector of keys.
    #[test]
    fn attention_matches_a_plain_softmax_per_head() {
        let (heads, head_dim) = (2, 3);
        let width = heads * head_dim;
        let spans = spans([1, 5, 11]);
        let tokens = spans.last().unwrap().end;
        let qkv: Vec<f32> = (0..tokens * 3 * width)
            .map(|i| ((i * 37 % 101) as f32 - 50.0) / 25.0)
            .collect();
        let bias = |h: usize, rel: isize| 0.1 * h as f32 - 0.05 * rel as f32;
        let got = attention(&qkv, &spans, heads, bias);
        let scale = 1.0 / (head_dim as f64).sqrt();
        let at = |t: usize, part: usize, h: usize, d: usize| {
            f64::from(qkv[t * 3 * width + part * width + h * head_dim + d])
        };
        for span in &spans {
            for h in 0..heads {
                for i in span.clone() {
                    let scores: Vec<f64> = span
                        .clone()
                        .map(|j| {
                            let dot: f64 =
                                (0..head_dim).map(|d| at(i, 0, h, d) * at(j, 1, h, d)).sum();
                            dot * scale + f64::from(bias(h, j as isize - i as isize))
                        })
                        .collect();
                    let max = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    let weights: Vec<f64> = scores.iter().map(|s| (s - max).exp()).collect();
                    let sum: f64 = weights.iter().sum();
                    for d in 0..head_dim {
                        let want: f64 = span
                            .clone()
                            .zip(&weights)
                            .map(|(j, w)| w / sum * at(j, 2, h, d))
                            .sum();
                        let have = f64::from(got[i * width + h * head_dim + d]);
                        assert!(
                            (have - want).abs() < 1e-5,
                            "token {i} head {h} channel {d}: {have} vs {want}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn pooled_rows_are_unit_means() {
        let x = [2.0, 4.0, 4.0, 4.0, 1.0, 0.0];
        let v = mean_pool_normalize(&x, &spans([2, 1]), 2);
        assert!((v[0][0] - 0.6).abs() < 1e-6 && (v[0][1] - 0.8).abs() < 1e-6);
        assert_eq!(v[1], vec![1.0, 0.0]);
    }
}
