//! The arithmetic of the passes: the kernels that differ by CPU, and the small row
//! operations built on them.

// Index loops over fixed-size rows read like the algebra and are what LLVM vectorises.
#![allow(clippy::needless_range_loop)]

use super::H;

/// Runs `pass` compiled for AVX2 and FMA when the CPU has them (pulp checks once, at run
/// time), else as built (SSE2 on x86-64). The passes are plain loops that LLVM vectorises;
/// inlined into pulp's AVX2 function they get 8-wide registers, one per 8-channel row, and
/// fused multiply-adds. (A closure would not do: it stays a function of its own, compiled
/// without the features.)
#[inline(always)]
pub(super) fn on_widest_simd<P: Pass>(pass: P) -> P::Output {
    #[cfg(target_arch = "x86_64")]
    if let Some(avx2) = pulp::x86::V3::try_new() {
        return avx2.vectorize(WithKernel(pass, Fma(avx2)));
    }
    pass.run(Portable)
}

/// One pass over the batch, given the CPU's kernels.
pub(super) trait Pass {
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
pub(super) const ROWS: usize = 4;

/// The arithmetic that differs by CPU.
pub(super) trait Kernels: Copy {
    /// `x · W` for `W` `[k][8]` with `k` from tens to hundreds: layer 1's products, most of
    /// an epoch.
    fn row_times(self, x: &[f32], w: &[f32]) -> [f32; H];
    /// [`Self::row_times`] of [`ROWS`] rows of one length against the same `W`.
    fn rows_times(self, xs: [&[f32]; ROWS], w: &[f32]) -> [[f32; H]; ROWS];
    /// `G = Σ_j t_jᵀ g_j` for `G` `[dim][8]`, `t_j` row `sentences[j]` of `text` (`[_][dim]`)
    /// and `g_j` row j of `g` (`[len(sentences)][8]`): a text block's weight gradient.
    fn outer_products(self, gw: &mut [f32], text: &[f32], sentences: &[usize], g: &[f32]);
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
    fn outer_products(self, gw: &mut [f32], text: &[f32], sentences: &[usize], g: &[f32]) {
        let dim = gw.len() / H;
        gw.fill(0.0);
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
    fn outer_products(self, gw: &mut [f32], text: &[f32], sentences: &[usize], g: &[f32]) {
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
                *row = cast(a);
            }
        }
        let done = tiles.len() * 8;
        rest.as_flattened_mut().fill(0.0);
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

/// `x · W` for a row `x` of length `k` and `W` `[k][8]`: the passes call it for the short
/// products (layer 2's, the cp nodes'), and [`Portable`] for the long ones too.
#[inline(always)]
pub(super) fn short_row_times<K: Kernels>(kernels: K, x: &[f32], w: &[f32]) -> [f32; H] {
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
pub(super) fn axpy<K: Kernels>(kernels: K, acc: &mut [f32], c: f32, x: &[f32]) {
    let acc: &mut [f32; H] = acc.try_into().expect("rows of 8");
    let x: &[f32; H] = x.try_into().expect("rows of 8");
    for j in 0..H {
        acc[j] = kernels.mul_add(c, x[j], acc[j]);
    }
}

/// `G += xᵀ g` for `G` `[len(x)][8]`.
#[inline(always)]
pub(super) fn outer_add<K: Kernels>(kernels: K, gw: &mut [f32], x: &[f32], g: &[f32; H]) {
    let (rows, _) = gw.as_chunks_mut::<H>();
    for (&xi, row) in x.iter().zip(rows) {
        axpy(kernels, row, xi, g);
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
                // Whatever the output held before is overwritten.
                let before: Vec<f32> = (0..dim * H).map(|_| next()).collect();
                let mut portable = before.clone();
                Portable.outer_products(&mut portable, &text, &sentences, &g);
                let mut fused = before.clone();
                avx2.vectorize(|| Fma(avx2).outer_products(&mut fused, &text, &sentences, &g));
                for i in 0..dim {
                    for c in 0..H {
                        let exact: f64 = sentences
                            .iter()
                            .enumerate()
                            .map(|(j, &s)| f64::from(text[s * dim + i]) * f64::from(g[j * H + c]))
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
