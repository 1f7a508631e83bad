//! Adam over the parameter arrays, whole or one share's part of them.

// Index loops over fixed-size rows read like the algebra and are what LLVM vectorises.
#![allow(clippy::needless_range_loop)]

use super::kernels::{Kernels, Pass, on_widest_simd};
use super::{NEGLIGIBLE_GRADIENT, below_to_zero};
use crate::ml::rgcn::params::Params;

/// Adam with PyTorch's defaults (β = 0.9, 0.999, ε = 1e-8, no weight decay), as the
/// reference run used.
#[derive(Clone)]
pub struct Adam {
    lr: f32,
    t: i32,
    m: Params,
    v: Params,
}

/// The arrays one step updates: all of them, or one share's layer-1 slabs (and `W_up` if it
/// is that share's) with the small arrays every share keeps a copy of.
#[derive(Clone, Copy)]
pub(super) enum Part<'a> {
    All,
    Share { slabs: &'a [usize], w_up: bool },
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
        self.step_part(params, grads, Part::All);
    }

    pub(super) fn step_part(&mut self, params: &mut Params, grads: &Params, part: Part<'_>) {
        on_widest_simd(AdamStep {
            adam: self,
            params,
            grads,
            part,
        });
    }

    /// Takes `other`'s moments for `slabs` of layer 1 and for `W_up`: what the second thread
    /// of a training stepped (both started from the same state and stepped as often).
    pub(super) fn take_part(&mut self, other: &Adam, slabs: &[usize]) {
        self.m.take_slabs_and_w_up(&other.m, slabs);
        self.v.take_slabs_and_w_up(&other.v, slabs);
        debug_assert_eq!(self.t, other.t, "both threads stepped as often");
    }

    /// One step of the arrays in `part`. Every update is element by element, so a share's
    /// part comes out bit for bit as the whole step would have it.
    #[inline(always)]
    fn step_inlined(&mut self, params: &mut Params, grads: &Params, part: Part<'_>) {
        self.t += 1;
        let bc1 = 1.0 - Self::BETA1.powi(self.t);
        let bc2 = 1.0 - Self::BETA2.powi(self.t);
        let step = self.lr / bc1;
        let inv_sqrt_bc2 = 1.0 / bc2.sqrt();
        let (m, v) = (&mut self.m, &mut self.v);
        let update = |p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]| {
            adam_update(p, g, m, v, step, inv_sqrt_bc2);
        };
        let (slabs, w_up): (&[usize], bool) = match part {
            Part::All => {
                update(&mut params.w1, &grads.w1, &mut m.w1, &mut v.w1);
                (&[], true)
            }
            Part::Share { slabs, w_up } => (slabs, w_up),
        };
        for &s in slabs {
            let r = params.w1_slab(s);
            update(
                &mut params.w1[r.clone()],
                &grads.w1[r.clone()],
                &mut m.w1[r.clone()],
                &mut v.w1[r],
            );
        }
        if w_up {
            update(&mut params.w_up, &grads.w_up, &mut m.w_up, &mut v.w_up);
        }
        update(&mut params.b1, &grads.b1, &mut m.b1, &mut v.b1);
        update(&mut params.w2, &grads.w2, &mut m.w2, &mut v.w2);
        update(&mut params.b2, &grads.b2, &mut m.b2, &mut v.b2);
        update(&mut params.w3, &grads.w3, &mut m.w3, &mut v.w3);
        update(&mut params.b3, &grads.b3, &mut m.b3, &mut v.b3);
    }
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

struct AdamStep<'a> {
    adam: &'a mut Adam,
    params: &'a mut Params,
    grads: &'a Params,
    part: Part<'a>,
}

impl Pass for AdamStep<'_> {
    type Output = ();
    #[inline(always)]
    fn run<K: Kernels>(self, _: K) {
        self.adam.step_inlined(self.params, self.grads, self.part);
    }
}
