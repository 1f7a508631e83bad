//! The encoder's dense layers, `x · W + b`, as a matrix product of our own over packed
//! weights.
//!
//! Why not burn's matmul: each call copies its input into a tensor and the product out of
//! it again before the bias pass, and gemm packs the weights anew whenever the batch has more
//! than a few rows. Here the weights are packed once, at load, into panels of [`NR`] output
//! columns in the order the kernel reads them; the input rows are packed once per product;
//! each tile of the product starts from the bias and goes straight to its place in the
//! output, the inner feed-forward layer's GELU applied on the way. `gemm::gemm` itself is out
//! of reach: it is `unsafe`, and the crate forbids unsafe code.
//!
//! The kernel is [`MR`] rows by [`NR`] columns, held in 12 of AVX2's 16 vector registers;
//! with FMA one step of `k` is two loads of weights, six broadcasts of inputs and twelve
//! fused multiply-adds. The blocks are sized so a task's packed rows stay in L2 and its
//! share of one weight panel in L1 while it is used for all of the task's rows.

use rayon::prelude::*;

/// Output columns of one weight panel: two 8-lane vectors.
const NR: usize = 16;
/// Input rows one kernel call computes.
const MR: usize = 6;
/// Input rows of one task: it reuses each weight panel for eight kernel calls.
const MB: usize = 8 * MR;
/// Steps of `k` per kernel call: a panel's share, 16 KB, stays in L1 while it is used for all
/// of a task's rows (a whole panel, up to 96 KB, did not).
const KC: usize = 256;
/// Weight panels (of [`NR`] columns) one task runs over: 64 columns, so even one short
/// sentence (one row block) splits into several tasks for the cores.
const PANELS_PER_TASK: usize = 4;

/// One packed row of a weight panel, aligned so each 8-lane half is one whole load inside a
/// cache line.
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Lanes([f32; NR]);

/// What is applied to each output after the bias.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(crate) enum Activation {
    None,
    /// The exact (erf) GELU of [`super::kernels::gelu`].
    Gelu,
}

/// A dense layer `x · W + b` with `W` packed for the kernel.
pub(crate) struct Dense {
    /// `W` in panels of [`NR`] columns, zero-padded past `d_out`: row `k` of panel `p` is
    /// `W[k][p · NR ..][.. NR]`, at `p · d_in + k`.
    panels: Vec<Lanes>,
    bias: Vec<f32>, // [d_out]
    d_in: usize,
}

impl Dense {
    /// From `W` as PyTorch stores it, row-major `[d_out][d_in]`.
    pub fn from_out_rows(w: &[f32], d_in: usize, bias: Vec<f32>) -> Self {
        let d_out = bias.len();
        assert_eq!(w.len(), d_in * d_out, "a weight per input and output");
        let n_panels = d_out.div_ceil(NR);
        let mut panels = vec![Lanes([0.0; NR]); n_panels * d_in];
        // Output `o` is lane `o % NR` of every row of panel `o / NR`.
        for (o, column) in w.chunks_exact(d_in).enumerate() {
            let panel = &mut panels[o / NR * d_in..][..d_in];
            for (row, &v) in panel.iter_mut().zip(column) {
                row.0[o % NR] = v;
            }
        }
        Self { panels, bias, d_in }
    }

    pub fn d_out(&self) -> usize {
        self.bias.len()
    }

    /// `act(x · W + b)`.
    ///
    /// # Shapes
    /// - x: `[rows][d_in]`
    /// - output: `[rows][d_out]`
    #[cfg(test)]
    pub fn forward(&self, x: &[f32], act: Activation) -> Vec<f32> {
        let mut y = Vec::new();
        self.forward_into(x, act, &mut PackedRows::default(), &mut y);
        y
    }

    /// `y = act(x · W + b)`, `y` resized to `[rows][d_out]`. `packed` and `y` are the
    /// caller's so one pass allocates (and zeroes) each buffer once, not once a product.
    pub fn forward_into(
        &self,
        x: &[f32],
        act: Activation,
        packed: &mut PackedRows,
        y: &mut Vec<f32>,
    ) {
        let (d_in, d_out) = (self.d_in, self.d_out());
        assert_eq!(x.len() % d_in, 0, "whole rows");
        let rows = x.len() / d_in;
        // The rows packed `MR` at a time, `k` major (`[micro block][k][MR]`, zero past the
        // last row), so the kernel reads them in order: once here, not once per task.
        let packed = &mut packed.0;
        packed.resize(rows.div_ceil(MR) * d_in, [0.0; MR]);
        packed
            .par_chunks_mut(d_in)
            .zip(x.par_chunks(MR * d_in))
            .for_each(|(packed, x)| {
                let filled = x.len() / d_in;
                for (i, row) in x.chunks_exact(d_in).enumerate() {
                    for (p, &v) in packed.iter_mut().zip(row) {
                        p[i] = v;
                    }
                }
                if filled < MR {
                    packed.iter_mut().for_each(|p| p[filled..].fill(0.0));
                }
            });
        // Each task owns its columns of its rows of `y`, one slice per row: the bias starts
        // its sums and the GELU is applied to each finished tile while it is in L1, so no
        // product needs a zeroed or blocked buffer, nor a pass of its own to unblock it.
        y.resize(rows * d_out, 0.0);
        let columns = PANELS_PER_TASK * NR;
        let mut tasks = Vec::with_capacity(rows.div_ceil(MB) * d_out.div_ceil(columns));
        for (b, block) in y.chunks_mut(MB * d_out).enumerate() {
            let micro = (b * MB / MR)..((b + 1) * MB).min(rows).div_ceil(MR);
            let first = tasks.len();
            for (g, bias) in self.bias.chunks(columns).enumerate() {
                tasks.push(Task {
                    a: &packed[micro.start * d_in..micro.end * d_in],
                    panels: &self.panels[g * PANELS_PER_TASK * d_in..]
                        [..bias.len().div_ceil(NR) * d_in],
                    bias,
                    d_in,
                    act,
                    out: Vec::with_capacity(MB),
                });
            }
            for row in block.chunks_mut(d_out) {
                for (task, part) in tasks[first..].iter_mut().zip(row.chunks_mut(columns)) {
                    task.out.push(part);
                }
            }
        }
        tasks.into_par_iter().for_each(Task::run);
    }
}

/// A product's input rows as the kernel reads them; see [`Dense::forward_into`].
#[derive(Default)]
pub(crate) struct PackedRows(Vec<[f32; MR]>);

/// One task's share of a product: a block of at most [`MB`] input rows times a run of
/// weight panels.
struct Task<'a> {
    a: &'a [[f32; MR]],  // the rows, packed: [micro blocks ≤ MB / MR][d_in][MR]
    panels: &'a [Lanes], // [panels][d_in]
    bias: &'a [f32],     // [the task's columns]
    d_in: usize,
    act: Activation,
    /// The task's columns of each of its rows of `y`.
    out: Vec<&'a mut [f32]>,
}

impl Task<'_> {
    fn run(self) {
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = pulp::x86::V3::try_new() {
            return simd.vectorize(WithKernel(self, Fma(simd)));
        }
        self.run_with(Portable);
    }

    /// Every panel against every micro block of rows, [`KC`] steps of `k` at a time, each
    /// [`MR`] × [`NR`] tile of `y` staged through registers: it starts as the bias, adds one
    /// run of `k` per visit, and takes the activation on the last.
    #[inline(always)]
    fn run_with<K: Kernel>(self, kernel: K) {
        let Self {
            a,
            panels,
            bias,
            d_in,
            act,
            mut out,
        } = self;
        for k0 in (0..d_in).step_by(KC) {
            let k = k0..(k0 + KC).min(d_in);
            let last = k.end == d_in;
            for (p, (w, bias)) in panels.chunks_exact(d_in).zip(bias.chunks(NR)).enumerate() {
                let w = &w[k.clone()];
                let cols = p * NR..p * NR + bias.len();
                for (a, rows) in a.chunks_exact(d_in).zip(out.chunks_mut(MR)) {
                    let mut tile = [[0f32; NR]; MR];
                    for (t, row) in tile.iter_mut().zip(rows.iter()) {
                        stage_in(t, if k0 == 0 { bias } else { &row[cols.clone()] });
                    }
                    kernel.block(&a[k.clone()], w, &mut tile);
                    if last && act == Activation::Gelu {
                        super::kernels::gelu(tile.as_flattened_mut());
                    }
                    for (t, row) in tile.iter().zip(rows.iter_mut()) {
                        stage_out(&mut row[cols.clone()], t);
                    }
                }
            }
        }
    }
}

/// One row of a tile from `y` (or the bias): a whole panel's width as one fixed-size copy,
/// which compiles to two vector moves.
#[inline(always)]
fn stage_in(tile_row: &mut [f32; NR], from: &[f32]) {
    match <&[f32; NR]>::try_from(from) {
        Ok(whole) => *tile_row = *whole,
        Err(_) => copy_edge(&mut tile_row[..from.len()], from),
    }
}

/// One row of a tile back to `y`, as [`stage_in`] reads it.
#[inline(always)]
fn stage_out(to: &mut [f32], tile_row: &[f32; NR]) {
    let n = to.len();
    match <&mut [f32; NR]>::try_from(&mut *to) {
        Ok(whole) => *whole = *tile_row,
        Err(_) => copy_edge(to, &tile_row[..n]),
    }
}

/// The last panel's columns when `d_out` is no multiple of [`NR`]. Out of line: inlined, LLVM
/// merged it with the whole-panel copy into one `memcpy` call of variable length.
#[cold]
#[inline(never)]
fn copy_edge(to: &mut [f32], from: &[f32]) {
    to.copy_from_slice(from);
}

struct WithKernel<'a, K>(Task<'a>, K);

impl<K: Kernel> pulp::NullaryFnOnce for WithKernel<'_, K> {
    type Output = ();
    #[inline(always)]
    fn call(self) {
        self.0.run_with(self.1);
    }
}

/// `out += a · w` for [`MR`] packed rows and one panel.
trait Kernel: Copy {
    fn block(self, a: &[[f32; MR]], w: &[Lanes], out: &mut [[f32; NR]; MR]);
}

/// Plain arithmetic, for CPUs without AVX2 and FMA (LLVM vectorises it as it can).
#[derive(Clone, Copy)]
struct Portable;

impl Kernel for Portable {
    #[inline(always)]
    fn block(self, a: &[[f32; MR]], w: &[Lanes], out: &mut [[f32; NR]; MR]) {
        let mut acc = *out;
        for (a, w) in a.iter().zip(w) {
            for (acc, &a) in acc.iter_mut().zip(a) {
                for (c, &w) in acc.iter_mut().zip(&w.0) {
                    *c += a * w;
                }
            }
        }
        *out = acc;
    }
}

/// Two 8-lane fused multiply-adds per row and step of `k`.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct Fma(pulp::x86::V3);

#[cfg(target_arch = "x86_64")]
impl Kernel for Fma {
    #[inline(always)]
    fn block(self, a: &[[f32; MR]], w: &[Lanes], out: &mut [[f32; NR]; MR]) {
        use pulp::bytemuck::cast;
        use pulp::f32x8;
        let simd = self.0;
        // Element by element: `out.map(cast)` went through an out-of-line `try_map` and a
        // `memcpy` of the whole tile.
        let mut acc = [[simd.splat_f32x8(0.0); 2]; MR];
        for (acc, o) in acc.iter_mut().zip(out.iter()) {
            *acc = cast(*o);
        }
        for (a, w) in a.iter().zip(w) {
            let [w0, w1]: [f32x8; 2] = cast(w.0);
            for (acc, &a) in acc.iter_mut().zip(a) {
                let a = simd.splat_f32x8(a);
                acc[0] = simd.mul_add_f32x8(a, w0, acc[0]);
                acc[1] = simd.mul_add_f32x8(a, w1, acc[1]);
            }
        }
        for (o, acc) in out.iter_mut().zip(acc) {
            *o = cast(acc);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn numbers(n: usize, seed: u64) -> Vec<f32> {
        let mut state = seed | 1;
        (0..n)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5
            })
            .collect()
    }

    /// Every shape the blocking has an edge at: rows around `MR` and `MB`, columns around
    /// `NR` and a task's panels, and a `d_in` that is no multiple of anything; the last shape
    /// is smaller than the ones before, so the reused buffers hold their leftovers.
    #[test]
    fn the_packed_product_is_the_plain_one() {
        let (mut packed, mut y) = (PackedRows::default(), Vec::new());
        for (rows, d_in, d_out) in [
            (1, 3, 1),
            (5, 8, 24),
            (6, 37, 16),
            (47, 16, 70),
            (48, 5, 64),
            (49, 384, 130),
            (100, 9, 65),
            (7, 384, 20),
        ] {
            let x = numbers(rows * d_in, 3);
            let w = numbers(d_out * d_in, 5);
            let bias = numbers(d_out, 7);
            let dense = Dense::from_out_rows(&w, d_in, bias.clone());
            for act in [Activation::None, Activation::Gelu] {
                let got = dense.forward(&x, act);
                // The same through buffers the shapes before left larger and dirty.
                dense.forward_into(&x, act, &mut packed, &mut y);
                assert_eq!(
                    y, got,
                    "{rows}x{d_in}x{d_out} {act:?} through reused buffers"
                );
                assert_eq!(got.len(), rows * d_out);
                for i in 0..rows {
                    for j in 0..d_out {
                        let mut want: f64 = bias[j].into();
                        for k in 0..d_in {
                            want += f64::from(x[i * d_in + k]) * f64::from(w[j * d_in + k]);
                        }
                        if act == Activation::Gelu {
                            want *= 0.5 * (1.0 + libm::erf(want / std::f64::consts::SQRT_2));
                        }
                        let g = f64::from(got[i * d_out + j]);
                        assert!(
                            (g - want).abs() < 1e-5,
                            "{rows}x{d_in}x{d_out} {act:?} at ({i}, {j}): {g} vs {want}"
                        );
                    }
                }
            }
        }
    }

    /// The portable kernel is what runs without AVX2; on this CPU it must give what the FMA
    /// one gives, up to rounding.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_fma_kernel_agrees_with_the_portable_one() {
        let Some(simd) = pulp::x86::V3::try_new() else {
            eprintln!("no AVX2 + FMA on this CPU: the portable kernel is the only one used");
            return;
        };
        let d_in = 384;
        let a: Vec<[f32; MR]> = numbers(d_in * MR, 11)
            .chunks_exact(MR)
            .map(|c| c.try_into().unwrap())
            .collect();
        let w: Vec<Lanes> = numbers(d_in * NR, 13)
            .chunks_exact(NR)
            .map(|c| Lanes(c.try_into().unwrap()))
            .collect();
        let mut portable = [[0.0; NR]; MR];
        let mut fused = [[0.0; NR]; MR];
        Portable.block(&a, &w, &mut portable);
        simd.vectorize(|| Fma(simd).block(&a, &w, &mut fused));
        for (p, f) in portable.iter().zip(&fused) {
            for (p, f) in p.iter().zip(f) {
                assert!((p - f).abs() < 1e-4, "{p} vs {f}");
            }
        }
    }
}
